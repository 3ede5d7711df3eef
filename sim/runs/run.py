"""One simulation run: config in, run directory (meta.json + timeseries.csv) out.

The loop is the paper's: 2.5 ms physics steps, the controller called every
second step (200 Hz) with its torques held in between. After every physics step
the joint velocities, foot contacts and foot slip are sampled, so power and energy
are integrated per physics step (torque held over the step times the velocity after
it), not from the 5 ms log. A fall (base below 0.10 m, roll or pitch beyond 60°, or
anything but a foot touching the ground) stops the run cleanly; the log up to the
fall is kept (the `limp` gait, the controller switched off, goes on after its fall so that the
robot is filmed lying still). `sim.runs.stability` decides whether the run counts (`stable`,
`unstable_reason`). Output is staged and renamed into place, so a failed or
interrupted run leaves no half-written directory.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import subprocess
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from sim.control.controller import Controller, LimpController
from sim.control.gait import gait_presets, load_gaits
from sim.control.locomotion import build_locomotion
from sim.control.locomotion import run_params as locomotion_run_params
from sim.control.model import ACTUATED, LEGS, ROBOT_FILE, SPINE_JOINTS, RobotModel, load_robot
from sim.control.rotation import matrix_to_rpy
from sim.control.stand import StandController, parse_stand_gains, read_stand_file
from sim.control.state import RobotState
from sim.control.strategies import Strategy, build_strategy
from sim.control.strategies import strategy_params as packaged_strategy_params
from sim.defaults import STRATEGY_NAMES
from sim.physics.world import DT_SIM, FRICTION, World
from sim.runs.arms import get_arm, physics_model
from sim.runs.energy import cost_of_transport, joint_power, limit_shares, split_power
from sim.runs.footfall import slip_shares
from sim.runs.runlog import BASE_COLUMNS, POWER_COLUMNS, REQUIRED_COLUMNS, RunMeta, staged_run_dir, write_run
from sim.runs.search_cost import cost_terms, family_weights, replay_spine_targets
from sim.runs.stability import judge, path_error
from spinestudy import __version__
from spinestudy.errors import SpineStudyError
from spinestudy.sourcehash import imported_sources, source_digest

STAND_GAIT = "stand"
LIMP_GAIT = "limp"  # zero torque: the robot collapses (attention-check traps, render/stimuli.py)
PASSIVE_GAITS = (STAND_GAIT, LIMP_GAIT)  # gaits that hold no velocity command and have no strategy tables
STEPS_PER_CONTROL = 2  # 200 Hz control over 400 Hz physics
DT_CONTROL = STEPS_PER_CONTROL * DT_SIM
START_DROP_M = 0.01  # the feet start this far above the ground, in the standing pose
STEADY_SETTLE_S = 1.0  # the steady window starts this long after the command is reached
MAX_DURATION_S = 600.0
FALL_HEIGHT_M = 0.10
FALL_TILT_RAD = math.radians(60.0)


def gait_names() -> tuple[str, ...]:
    """Every gait `simulate` accepts: stand, limp and the gaits of sim/config/gaits.toml."""
    return (*PASSIVE_GAITS, *sorted(load_gaits()))


def default_command(gait: str) -> tuple[float, float]:
    """The (cmd_vx, cmd_wz) a gait runs at when none is given: none for stand, else the gait's
    `command` in sim/config/gaits.toml (the paper's), so `--gait walk` walks rather than treads."""
    check_gait(gait)
    return (0.0, 0.0) if gait in PASSIVE_GAITS else load_gaits()[gait].command


def check_gait(gait: str) -> None:
    gaits = gait_names()
    if gait not in gaits:
        raise SpineStudyError(f"unknown gait {gait!r}; valid gaits: {', '.join(gaits)}")


def controller_params(gait: str, timing: str | None = None) -> dict[str, Any]:
    """The controller's raw parameter table for a gait (at a timing preset), recorded in (and hashed with)
    the config."""
    if gait == STAND_GAIT:
        return read_stand_file()
    if gait == LIMP_GAIT:
        return {}
    return locomotion_run_params(gait, timing)


def resolve_timing(gait: str, timing: str | None, arm: str) -> str | None:
    """The timing preset a run uses: the one asked for, else the arm's, else the gait's default; None for a
    gait with a single timing. An arm's preset wins: the original arm is the original code's timing."""
    check_gait(gait)
    presets = () if gait in PASSIVE_GAITS else gait_presets(gait)
    arm_timing = get_arm(arm).timing
    if not presets:
        if timing is not None:
            raise SpineStudyError(
                f"gait {gait!r} has a single timing; --timing {timing} applies to a gait with presets"
            )
        return None
    chosen = arm_timing if arm_timing in presets else (timing or presets[0])
    if chosen not in presets:
        raise SpineStudyError(f"unknown timing preset {chosen!r} for gait {gait!r}; presets: {', '.join(presets)}")
    return chosen


@dataclass(frozen=True)
class RunConfig:
    """Everything that determines a run; `digest` is the sweep cache key, and covers the sim code too."""

    gait: str
    strategy: str = "fixed"
    cmd_vx: float = 0.0  # m/s, body forward
    cmd_wz: float = 0.0  # rad/s, yaw rate
    duration: float = 10.0  # s of simulated time
    seed: int = 0  # recorded for repeat runs; the simulation itself is deterministic
    strategy_params: dict[str, Any] = field(default_factory=dict)  # raw strategy tables (empty for stand)
    params: dict[str, Any] = field(default_factory=dict)  # raw controller tables (see controller_params)
    arm: str = "none"  # comparison arm, sim.runs.arms: "none" or "original"
    timing: str | None = None  # the gait's timing preset (gaits.toml), None for a gait with one timing

    @classmethod
    def create(
        cls,
        gait: str,
        strategy: str = "fixed",
        cmd_vx: float = 0.0,
        cmd_wz: float = 0.0,
        duration: float = 10.0,
        seed: int = 0,
        strategy_params: dict[str, Any] | None = None,
        params: dict[str, Any] | None = None,
        arm: str = "none",
        timing: str | None = None,
    ) -> RunConfig:
        """A validated config; parameters not given are read from the packaged TOML files."""
        config = cls(gait, strategy, float(cmd_vx), float(cmd_wz), float(duration), int(seed), arm=arm)
        config.validate()
        timing = resolve_timing(gait, timing, arm)
        if strategy_params is None:
            strategy_params = {} if gait in PASSIVE_GAITS else packaged_strategy_params(strategy, gait)
        return cls(
            gait,
            strategy,
            float(cmd_vx),
            float(cmd_wz),
            float(duration),
            int(seed),
            dict(strategy_params),
            dict(controller_params(gait, timing) if params is None else params),
            arm,
            timing,
        )

    def validate(self) -> None:
        check_gait(self.gait)
        get_arm(self.arm)
        if self.strategy not in STRATEGY_NAMES:
            raise SpineStudyError(f"unknown strategy {self.strategy!r}; valid strategies: {', '.join(STRATEGY_NAMES)}")
        for name in ("cmd_vx", "cmd_wz", "duration"):
            if not math.isfinite(getattr(self, name)):
                raise SpineStudyError(f"{name} must be a finite number, got {getattr(self, name)}")
        if not 0.0 < self.duration <= MAX_DURATION_S:
            raise SpineStudyError(f"duration must be in (0, {MAX_DURATION_S:g}] s, got {self.duration:g}")
        if self.gait in PASSIVE_GAITS and (self.cmd_vx != 0.0 or self.cmd_wz != 0.0):
            raise SpineStudyError(f"gait {self.gait!r} holds still: give no velocity command (cmd_vx = cmd_wz = 0)")

    def to_dict(self) -> dict[str, Any]:
        """The full parameter set: config fields plus the robot description's and the sim code's hashes."""
        return {**asdict(self), "robot_sha256": _robot_digest(), "sim_source_sha256": sim_source_digest()}

    def digest(self) -> str:
        canonical = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canonical.encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class RunSummary:
    stable: bool
    unstable_reason: str | None
    fall_time: float | None
    mean_vx: float | None
    mean_wz: float | None
    cot: float | None
    cot_legs: float | None
    search_cost: float | None
    run_dir: Path


def build_controller(config: RunConfig, model: RobotModel) -> Controller:
    """The controller for a gait: stand (spine locked for 'fixed'), none for limp, or locomotion for walk,
    trot and turn."""
    if config.gait == LIMP_GAIT:
        return LimpController()
    if config.gait == STAND_GAIT:
        locked = SPINE_JOINTS if config.strategy == "fixed" else ()
        return StandController(model, parse_stand_gains(config.params, "stand parameters"), locked)
    strategy = run_strategy(config)
    return build_locomotion(model, config.gait, config.cmd_vx, config.cmd_wz, strategy, config.params)


def start_height(model: RobotModel) -> float:
    """Base height that puts the lowest foot START_DROP_M above the ground in the standing pose."""
    feet = model.foot_positions(np.eye(4), model.standing_pose())
    return float(-feet[:, 2].min() + model.foot_radius + START_DROP_M)


def fall_reason(state: RobotState, body_on_ground: bool, rpy: np.ndarray | None = None) -> str | None:
    """Why the run has fallen, or None; `rpy` is the base's roll, pitch and yaw when the caller has them."""
    roll, pitch, _ = matrix_to_rpy(state.base_rot) if rpy is None else rpy
    if state.base_pos[2] < FALL_HEIGHT_M:
        return f"base height {state.base_pos[2]:.3f} m below {FALL_HEIGHT_M} m"
    if abs(roll) > FALL_TILT_RAD or abs(pitch) > FALL_TILT_RAD:
        return f"tilted beyond 60 degrees (roll {math.degrees(roll):.0f}, pitch {math.degrees(pitch):.0f})"
    if body_on_ground:
        return "the body touched the ground"
    return None


@dataclass
class _Steps:
    """Per physics step: the torque held over it, and the robot sampled after it."""

    t: np.ndarray  # (n,) end of the step, s
    tau: np.ndarray  # (n, 16)
    dq: np.ndarray  # (n, 16)
    contacts: np.ndarray  # (n, 4) bool
    slip: np.ndarray  # (n, 4) m/s

    @classmethod
    def empty(cls, n: int) -> _Steps:
        return cls(np.zeros(n), np.zeros((n, 16)), np.zeros((n, 16)), np.zeros((n, 4), bool), np.zeros((n, 4)))

    def head(self, n: int) -> _Steps:
        return _Steps(self.t[:n], self.tau[:n], self.dq[:n], self.contacts[:n], self.slip[:n])


def simulate(config: RunConfig, out_dir: Path, progress: bool = False, search_cost: bool = False) -> RunSummary:
    """Run one simulation and write its run directory atomically.

    With `search_cost`, meta.json also records the paper's search cost of the run (sim.experiments.search; it takes
    a fraction of a second, so sweeps leave it out).
    """
    config.validate()
    with staged_run_dir(out_dir) as staging:
        model = load_robot()
        controller = build_controller(config, model)
        world = World(
            physics_model(model, config.arm),
            [0.0, 0.0, start_height(model)],
            model.standing_pose(),
            locked_joints=controller.locked_joints,
        )
        calls = round(config.duration / DT_CONTROL)
        log: np.ndarray | None = None  # one row per control call, allocated once the telemetry's keys are known
        steps, k = _Steps.empty(calls * STEPS_PER_CONTROL), 0
        step_t, step_tau, step_dq, step_contacts, step_slip = steps.t, steps.tau, steps.dq, steps.contacts, steps.slip
        extra_keys: list[str] = []
        fall: tuple[float, str] | None = None
        rows = 0
        stopped = False  # the loop ended at the fall (every gait but limp)
        started = time.perf_counter()
        state = world.state()
        for _ in tqdm(range(calls), desc=f"simulate {config.gait}", unit="step", disable=not progress, leave=False):
            rpy = matrix_to_rpy(state.base_rot)
            reason = fall_reason(state, world.body_on_ground(), rpy)
            tau = world.apply(controller.torques(state))
            telemetry = controller.telemetry()
            if log is None:
                extra_keys = sorted(set(telemetry) - set(BASE_COLUMNS))
                log = np.zeros((calls, len(REQUIRED_COLUMNS) + len(extra_keys)))
            _fill_row(log[rows], state, rpy, tau, telemetry, extra_keys)
            rows += 1
            if reason is not None and fall is None:
                fall = (state.t, reason)
            if fall is not None and config.gait != LIMP_GAIT:
                stopped = True
                break
            for _ in range(STEPS_PER_CONTROL):
                world.step()
                sample = world.sample()
                step_t[k], step_tau[k], step_dq[k] = sample.t, tau, sample.dq
                step_contacts[k], step_slip[k] = sample.contacts, sample.slip_speed
                k += 1
            state = world.state()
        wall = time.perf_counter() - started
        steps = steps.head(k)
        assert log is not None  # the loop ran at least once: calls >= 1
        table = pd.DataFrame(log[:rows], columns=list(REQUIRED_COLUMNS) + extra_keys)
        _log_power(table, steps, stopped)
        summary_fields = _summarise(config, table, steps, world.mass, model, fall)
        simulated = fall[0] if stopped and fall is not None else float(table["t"].iloc[-1] + DT_CONTROL)
        meta = RunMeta(
            gait=config.gait,
            strategy=config.strategy,
            arm=config.arm,
            timing=config.timing,
            cmd_vx=config.cmd_vx,
            cmd_wz=config.cmd_wz,
            duration=config.duration,
            dt_sim=DT_SIM,
            dt_control=DT_CONTROL,
            fall_time=None if fall is None else fall[0],
            fall_reason=None if fall is None else fall[1],
            **summary_fields,
            mass=world.mass,
            friction=FRICTION,
            params=config.to_dict(),
            digest=config.digest(),
            seed=config.seed,
            version=__version__,
            git_revision=git_revision(),
            wall_time_s=wall,
            real_time_factor=simulated / wall if wall > 0 else 0.0,
            rows=len(table),
            search_cost=_search_cost(config, table) if search_cost and summary_fields["stable"] else None,
        )
        write_run(staging, meta, table)
    return RunSummary(
        stable=meta.stable,
        unstable_reason=meta.unstable_reason,
        fall_time=meta.fall_time,
        mean_vx=meta.mean_vx,
        mean_wz=meta.mean_wz,
        cot=meta.cot,
        cot_legs=meta.cot_legs,
        search_cost=meta.search_cost,
        run_dir=Path(out_dir),
    )


def run_strategy(config: RunConfig) -> Strategy:
    """A run's spine strategy, built from its stored tables in its arm."""
    return build_strategy(config.strategy, config.strategy_params, get_arm(config.arm).strategy)


def spine_replay(config: RunConfig) -> tuple[Strategy, np.ndarray]:
    """A fresh strategy of a locomotion run and its controller's neutral footholds: what replaying the run's
    spine targets from its log needs (`replay_spine_targets`)."""
    strategy = run_strategy(config)
    controller = build_locomotion(load_robot(), config.gait, config.cmd_vx, config.cmd_wz, strategy, config.params)
    return strategy, controller.neutral_feet


def _search_cost(config: RunConfig, table: pd.DataFrame) -> float | None:
    """The paper's search cost of a run with its strategy family's weights; None for the fixed spine or stand."""
    weights = None if config.gait in PASSIVE_GAITS else family_weights(config.strategy)
    if weights is None:
        return None
    return cost_terms(table, replay_spine_targets(table, *spine_replay(config))).weighted(weights)


def _fill_row(
    row: np.ndarray,
    state: RobotState,
    rpy: np.ndarray,
    tau: np.ndarray,
    telemetry: dict[str, float],
    extra_keys: list[str],
) -> None:
    """One log row, written in place in REQUIRED_COLUMNS order then `extra_keys`; its power columns stay 0 and
    are filled in from the physics steps afterwards (`_log_power`)."""
    row[0] = state.t
    row[1:4], row[4:7], row[7:10], row[10:13] = state.base_pos, rpy, state.base_vel, state.base_omega
    row[13], row[14], row[15] = telemetry.get("cmd_vx", 0.0), telemetry.get("cmd_wz", 0.0), telemetry.get("phase", 0.0)
    n = len(ACTUATED)
    row[16 : 16 + n], row[16 + n : 16 + 2 * n], row[16 + 2 * n : 16 + 3 * n] = state.q, state.dq, tau
    feet = 16 + 3 * n
    block = row[feet : feet + 7 * len(LEGS)].reshape(len(LEGS), 7)
    block[:, 0], block[:, 1:4], block[:, 4:7] = state.contacts, state.grf, state.foot_pos
    for i, key in enumerate(extra_keys):
        row[len(REQUIRED_COLUMNS) + i] = telemetry[key]


def _log_power(table: pd.DataFrame, steps: _Steps, fell: bool) -> None:
    """Each log row's power: the mean over the physics steps of its 5 ms interval, so the log's mean is the
    per-step integral. The row at which a fall is detected has no interval after it: its power is the held
    torque at the velocity read then."""
    power = joint_power(steps.tau, steps.dq).reshape(-1, STEPS_PER_CONTROL, len(ACTUATED)).mean(axis=1)
    if fell:
        last = table.iloc[-1]
        tau = last[[f"tau_{j}" for j in ACTUATED]].to_numpy(float)
        dq = last[[f"dq_{j}" for j in ACTUATED]].to_numpy(float)
        power = np.vstack([power, joint_power(tau, dq)])
    for column, values in zip(POWER_COLUMNS, split_power(power), strict=True):
        table[column] = values


def _summarise(
    config: RunConfig,
    table: pd.DataFrame,
    steps: _Steps,
    mass: float,
    model: RobotModel,
    fall: tuple[float, str] | None,
) -> dict[str, Any]:
    """Stability, means over the steady window (from STEADY_SETTLE_S after the logged command first equals the
    config's), and the energy, limit and slip accounting over the CoT window (the steady window, or with
    arm "original" the whole run from t = 0)."""
    t = table["t"].to_numpy()
    yaw = table["base_yaw"].to_numpy()
    deviation = path_error(
        t, table[["base_x", "base_y"]].to_numpy(), float(yaw[0]), table["cmd_vx"].to_numpy(), table["cmd_wz"].to_numpy()
    )
    out: dict[str, Any] = {
        "steady_start": None,
        "mean_vx": None,
        "mean_wz": None,
        "max_path_error_m": float(deviation.max()),
        "cot_window_start": None,
        "cot": None,
        "cot_legs": None,
        "mean_power_w": None,
        "mean_power_spine_w": None,
        "mean_power_legs_w": None,
        "energy_j": None,
        "joint_limits": None,
        "foot_slip": None,
    }
    reached = np.isclose(table["cmd_vx"], config.cmd_vx, atol=1e-9) & np.isclose(
        table["cmd_wz"], config.cmd_wz, atol=1e-9
    )
    if reached.any() and t[-1] >= t[reached][0] + STEADY_SETTLE_S:
        out["steady_start"] = steady_start = float(t[reached][0] + STEADY_SETTLE_S)
        window = t >= steady_start
        forward = table["base_vx"].to_numpy() * np.cos(yaw) + table["base_vy"].to_numpy() * np.sin(yaw)
        out["mean_vx"] = float(forward[window].mean())
        out["mean_wz"] = float(table["base_wz"].to_numpy()[window].mean())
        out["cot_window_start"] = 0.0 if get_arm(config.arm).cot_from_start else steady_start
    verdict = judge(
        None if fall is None else fall[1],
        out["max_path_error_m"],
        config.cmd_vx,
        config.cmd_wz,
        out["mean_vx"],
        out["mean_wz"],
    )
    out["stable"] = verdict is None
    out["unstable_reason"] = None if verdict is None else verdict.kind
    out["unstable_detail"] = None if verdict is None else verdict.detail
    if out["cot_window_start"] is None or fall is not None:
        return out
    counted = steps.t - DT_SIM >= out["cot_window_start"] - 1e-9  # steps that start inside the window
    power = joint_power(steps.tau[counted], steps.dq[counted])
    total, spine, legs = split_power(power)
    velocity_share, torque_share = limit_shares(
        steps.tau[counted], steps.dq[counted], model.effort_limits, model.velocity_limits
    )
    slip = slip_shares(steps.contacts[counted], steps.slip[counted])
    out.update(
        {
            "cot": cost_of_transport(total, mass, config.cmd_vx),
            "cot_legs": cost_of_transport(legs, mass, config.cmd_vx),
            "mean_power_w": float(total.mean()),
            "mean_power_spine_w": float(spine.mean()),
            "mean_power_legs_w": float(legs.mean()),
            "energy_j": float(total.sum() * DT_SIM),
            "joint_limits": {
                joint: {"velocity": float(v), "torque": float(tq), "peak_velocity": float(peak)}
                for joint, v, tq, peak in zip(
                    ACTUATED, velocity_share, torque_share, np.abs(steps.dq[counted]).max(axis=0), strict=True
                )
            },
            "foot_slip": {
                leg: None if np.isnan(share) else float(share) for leg, share in zip(LEGS, slip, strict=True)
            },
        }
    )
    return out


@functools.cache
def git_revision() -> str | None:
    """The source tree's git commit, or None outside a checkout."""
    try:
        result = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return result.stdout.strip() or None


@functools.cache
def _robot_digest() -> str:
    return hashlib.sha256(ROBOT_FILE.read_bytes()).hexdigest()


# the packages whose code a run executes; numpy, DART and the rest are pinned by the environment, not hashed
RUN_CODE_PACKAGES = ("sim", "spinestudy")


def run_source_digest(base: Path) -> str:
    """The run code's version for the packages under `base`: a hash of the source of every module a run
    imports (this module and what it imports, in sim and spinestudy; not the commands, plots, sweeps or
    searches), and of the one configuration file a run reads without recording it (the search weights
    behind `search_cost`). The other configuration files are recorded as raw tables in `params`, the
    robot as `robot_sha256`."""
    sources = imported_sources(base, __name__, RUN_CODE_PACKAGES)
    return source_digest(base, (), extra=(*sources, base / "sim" / "config" / "search.toml"))


@functools.cache
def sim_source_digest() -> str:
    """`run_source_digest` of the installed code; cached, since the source does not change while a process runs."""
    return run_source_digest(Path(__file__).parents[2])
