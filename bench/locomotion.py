"""Locomotion cost: closed-loop vs physics-only real-time factor, MPC build and solve times.

Runs a 10 s fixed-spine trot at 0.6 m/s from standing (the run loop of sim/runs/run.py:
controller every second 2.5 ms step, torques held) and times each part in the same run.
The real-time factors are wall-clock (and per CPU second of this process); the per-part costs
and the MPC timings are thread CPU time, so a busy machine inflates the first but not the second.
The controller's compiled kernels (sim/control/jit.py) are loaded by a throwaway controller first and
that one-off cost is printed on its own: a process pays it once, not per run.
The MPC's build is the QP from the state (the contact schedule, the inputs, the horizon reference,
the condensing: one kernel call), its solve daqp's.
Targets on the 2-core study machine: closed-loop RTF >= 9, controller <= 2.5x the physics
step, MPC build + solve median <= 0.5 ms and p99 <= 2 ms. Use an otherwise idle machine:
    .venv/bin/python bench/locomotion.py [--gait trot] [--vx 0.6] [--wz 0] [--duration 10]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from sim.control.locomotion import LocomotionController, build_locomotion, run_params
from sim.control.model import RobotModel, load_robot
from sim.control.strategies import load_strategy
from sim.physics.world import DT_SIM, World
from sim.runs.run import STEPS_PER_CONTROL, RunConfig, simulate, start_height


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gait", default="trot")
    parser.add_argument("--vx", type=float, default=0.6)
    parser.add_argument("--wz", type=float, default=0.0)
    parser.add_argument("--duration", type=float, default=10.0)
    args = parser.parse_args()

    model = load_robot()
    kernels_start = time.perf_counter()
    build(model, args)[0].torques(World(model, [0.0, 0.0, start_height(model)], model.standing_pose()).state())
    kernels_s = time.perf_counter() - kernels_start
    controller, world = build(model, args)
    mpc = MpcTimes(controller)
    calls = round(args.duration / (STEPS_PER_CONTROL * DT_SIM))
    t_state = t_control = t_physics = 0.0
    control_s, build_s, solve_s = np.zeros(calls), np.zeros(calls), np.zeros(calls)
    load_before = os.getloadavg()[0]
    cpu_start, start = time.process_time(), time.perf_counter()
    clock = time.thread_time  # CPU time of this thread: parts are not inflated by other processes
    for i in tqdm(range(calls), desc=f"{args.gait} {args.vx:g} m/s", unit="step", leave=False):
        t0 = clock()
        state = world.state()
        t1 = clock()
        tau = controller.torques(state)
        t2 = clock()
        world.apply(tau)
        world.step(STEPS_PER_CONTROL)
        t3 = clock()
        t_state, t_control, t_physics = t_state + t1 - t0, t_control + t2 - t1, t_physics + t3 - t2
        control_s[i], build_s[i], solve_s[i] = t2 - t1, mpc.build_s, mpc.solve_s
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    state = world.state()
    simulated = calls * STEPS_PER_CONTROL * DT_SIM
    physics_step_ms = 1e3 * t_physics / (calls * STEPS_PER_CONTROL)
    mpc_ms = 1e3 * (build_s + solve_s)

    print(
        f"{args.duration:g} s {args.gait} at {args.vx:g} m/s, {args.wz:g} rad/s (fixed spine); "
        f"base travelled {state.base_pos[0]:.2f} m, height {state.base_pos[2]:.3f} m at the end"
    )
    print(f"  load average before the run  : {load_before:.2f} on {os.cpu_count()} cores (others slow this down)")
    print(f"  first control call in a process (kernels load or compile), not timed below: {kernels_s:.2f} s")
    print(
        f"  closed-loop real-time factor : {simulated / wall:6.2f}   (target >= 9); "
        f"{simulated / cpu:.2f} per CPU second of this process"
    )
    print(f"  physics-only real-time factor: {simulated / t_physics:6.2f}   (world.step alone, CPU time)")
    print("  per-part costs below are CPU time of this thread")
    print(f"  physics step                 : {physics_step_ms:6.3f} ms")
    print(f"  state snapshot per call      : {1e3 * t_state / calls:6.3f} ms")
    print(
        f"  controller per call (200 Hz) : median {1e3 * np.median(control_s):.3f} ms, "
        f"p99 {1e3 * np.percentile(control_s, 99):.3f} ms = {1e3 * np.median(control_s) / physics_step_ms:.1f}x "
        f"the physics step (target <= 2.5x)"
    )
    for name, values in (("build", 1e3 * build_s), ("solve", 1e3 * solve_s), ("build + solve", mpc_ms)):
        print(f"  MPC {name:13s}: median {np.median(values):.3f} ms, p99 {np.percentile(values, 99):.3f} ms")
    print("  (targets: build + solve median <= 0.5 ms, p99 <= 2 ms)")
    run_cpu, run_wall = simulate_cost(args)
    print(
        f"  sim.runs.run.simulate, same run, fall checks and log rows: real-time factor {simulated / run_wall:.2f}, "
        f"{simulated / run_cpu:.2f} per CPU second"
    )


class MpcTimes:
    """The MPC's build and solve times (this thread's CPU) of a controller's last step, kept by wrapping its
    stance part: the solve is StanceMpc.solve_condensed (daqp), the build the rest of the stance update
    (the contact schedule, the QP's inputs, the condensing: one kernel call)."""

    def __init__(self, controller: LocomotionController) -> None:
        self.build_s = self.solve_s = 0.0
        stance = controller.stance
        update, solve = stance.update, stance.mpc.solve_condensed

        def timed_solve(*args: Any) -> np.ndarray:
            start = time.thread_time()
            forces = solve(*args)
            self.solve_s = time.thread_time() - start
            return forces

        def timed_update(*args: Any) -> np.ndarray:
            start = time.thread_time()
            forces = update(*args)
            self.build_s = time.thread_time() - start - self.solve_s
            return forces

        stance.mpc.solve_condensed = timed_solve  # type: ignore[method-assign]
        stance.update = timed_update  # type: ignore[method-assign]


def simulate_cost(args: argparse.Namespace) -> tuple[float, float]:
    """CPU and wall seconds of the same run through sim.runs.run.simulate, which the sweeps and searches use."""
    config = RunConfig.create(gait=args.gait, cmd_vx=args.vx, cmd_wz=args.wz, duration=args.duration)
    with tempfile.TemporaryDirectory() as tmp:
        cpu_start, start = time.process_time(), time.perf_counter()
        simulate(config, Path(tmp) / "run")
        return time.process_time() - cpu_start, time.perf_counter() - start


def build(model: RobotModel, args: argparse.Namespace) -> tuple[LocomotionController, World]:
    """A fixed-spine controller for the command and the world it runs in, standing."""
    controller = build_locomotion(
        model, args.gait, args.vx, args.wz, load_strategy("fixed", args.gait), run_params(args.gait)
    )
    world = World(model, [0.0, 0.0, start_height(model)], model.standing_pose(), locked_joints=controller.locked_joints)
    return controller, world


if __name__ == "__main__":
    main()
