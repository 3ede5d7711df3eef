"""The walking, trotting and turning controller: phase clock, swing legs, MPC stance forces.

The controller is made of parts (sim/control/locomotion_parts.py), each with reset and update, run in
this order each control step (200 Hz): ramp the commands, advance the phase clock, plan
each swing foot's Bezier arc to its Raibert foothold and track it with joint PD
on the inverse kinematics, solve the RF-MPC for the stance forces and map them
to joint torques with tau = -J^T f. The spine follows its strategy with PD plus
the feed-forward torque it needs to carry the stance feet's forces; the fixed
strategy has the world lock it instead.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field

from sim.control.gait import GaitSpec, gait_table, parse_gait
from sim.control.kinematics import Kinematics, composite_body, spine_inertia_shares, stance_torques_kernel
from sim.control.locomotion_parts import SPINE, CommandRamp, GaitClock, SpineControl, StanceForces, SwingLegs
from sim.control.model import SPINE_JOINTS, RobotModel
from sim.control.mpc import MpcParams, rigid_body
from sim.control.state import RobotState
from sim.control.strategies import Strategy
from sim.control.swing import SwingParams
from spinestudy.config import ConfigModel, Float, NonNegative, Positive, parse_config
from spinestudy.errors import SpineStudyError
from spinestudy.tomlfile import read_validated

LOCOMOTION_FILE = Path(__file__).parents[1] / "config" / "locomotion.toml"


class OriginalSwingPd(ConfigModel):
    """The original code's swing PD: tau = kp e + kd (e / lead_s - q'), the same on every leg joint."""

    kp: NonNegative
    kd: NonNegative
    lead_s: Positive

    def joint_gains(self) -> tuple[float, float]:
        """Its stiffness and damping as a PD on (e, -q'): kp + kd / lead_s and kd."""
        return self.kp + self.kd / self.lead_s, self.kd


class SwingGains(ConfigModel):
    """Joint PD that tracks the swing arc, shaped by the leg's inertia: tau = M0 (wn² e + 2 zeta wn ė).

    M0 is the leg's joint-space inertia (roll, pitch, knee) at mid-swing, so every direction of the
    leg gets the same natural frequency and damping ratio; docs/control.md explains why diagonal
    gains chattered under the 5 ms torque hold.
    """

    law: Literal["inertia", "original"]  # "original": the original code's PD (`original`), no feed-forward
    natural_frequency_radps: Positive
    damping_ratio: Positive
    touchdown_progress: Annotated[Float, Field(ge=0.0, le=1.0)]  # from this share of the swing on, a foot
    # that touches the ground is held there
    original: OriginalSwingPd


class LocomotionParams(ConfigModel):
    """sim/config/locomotion.toml: every key required, none unknown."""

    height_m: Positive
    neutral_front_m: tuple[NonNegative, NonNegative]  # front feet's neutral foothold: x ahead of the base, |y|
    neutral_rear_m: tuple[NonNegative, NonNegative]  # rear feet's: x behind the base, |y|
    accel_mps2: NonNegative
    yaw_accel_radps2: NonNegative
    leash_m: NonNegative
    leash_rad: NonNegative
    swing: SwingParams
    swing_pd: SwingGains
    mpc: MpcParams


def read_locomotion_file(path: Path = LOCOMOTION_FILE) -> dict[str, Any]:
    """The raw parameter table (what a run records and hashes), validated."""
    return read_validated(path, "locomotion parameters", parse_locomotion_params)


def load_locomotion_params(path: Path = LOCOMOTION_FILE) -> LocomotionParams:
    return parse_locomotion_params(read_locomotion_file(path), str(path))


def parse_locomotion_params(raw: dict[str, Any], source: str) -> LocomotionParams:
    """Typed parameters from the raw table; errors name the source and the key."""
    return parse_config(raw, LocomotionParams, source)


def run_params(gait: str, timing: str | None = None) -> dict[str, Any]:
    """The raw tables a walk, trot or turn run records and hashes: its gait (at a timing preset, None for
    the gait's default) and the controller's."""
    return {"gait": gait_table(gait, timing), "locomotion": read_locomotion_file()}


def build_locomotion(
    model: RobotModel, gait: str, cmd_vx: float, cmd_wz: float, strategy: Strategy, params: dict[str, Any]
) -> LocomotionController:
    """The controller for a run, from the raw tables `run_params` gave (possibly edited)."""
    if set(params) != {"gait", "locomotion"}:
        raise SpineStudyError(f"locomotion run parameters need 'gait' and 'locomotion' tables, got {sorted(params)}")
    spec = parse_gait(gait, params["gait"], "run parameters")
    controller_params = parse_locomotion_params(params["locomotion"], "run parameters")
    return LocomotionController(model, spec, cmd_vx, cmd_wz, strategy, controller_params)


class LocomotionController:
    """Implements sim.control.controller.Controller for walk, trot and turn, as a composition of parts
    (sim.control.locomotion_parts): commands, gait clock, swing legs, stance MPC and spine, each with reset/update."""

    def __init__(
        self,
        model: RobotModel,
        gait: GaitSpec,
        cmd_vx: float,
        cmd_wz: float,
        strategy: Strategy,
        params: LocomotionParams | None = None,
    ) -> None:
        p = self.params = params or load_locomotion_params()
        self.gait = gait
        self.strategy = strategy
        self.locked_joints: tuple[str, ...] = SPINE_JOINTS if strategy.locks_spine else ()
        self.kin = Kinematics(model)
        mass, com_base, inertia = composite_body(model, model.standing_pose())
        _, hips, _ = self.kin.evaluate(np.eye(4), model.standing_pose())
        (fx, fy), (rx, ry) = p.neutral_front_m, p.neutral_rear_m
        neutral = np.array([[fx, fy, 0.0], [fx, -fy, 0.0], [-rx, ry, 0.0], [-rx, -ry, 0.0]])
        neutral[:, 2] = -(p.height_m - model.foot_radius)
        self.neutral_feet = neutral  # (4, 3) base frame: the original's neutral footholds, on the ground
        self.commands = CommandRamp(cmd_vx, cmd_wz, p.accel_mps2, p.yaw_accel_radps2, p.leash_m, p.leash_rad)
        self.clock = GaitClock(gait)
        gains = p.swing_pd
        self.swing = SwingLegs(
            model,
            self.kin,
            neutral,
            hips,
            p.swing,
            gains.natural_frequency_radps,
            gains.damping_ratio,
            gains.touchdown_progress,
            gains.original.joint_gains() if gains.law == "original" else None,
        )
        self.stance = StanceForces(
            gait,
            p.mpc,
            rigid_body(mass, inertia),
            com_base,
            spine_inertia_shares(model, model.standing_pose()),
            p.height_m,
            spine_free=not strategy.locks_spine,
        )
        self.spine = SpineControl(strategy, neutral)
        self.reset()

    def reset(self) -> None:
        """Back to the start of a run: from rest, phase 0, every leg in stance."""
        self._t_prev: float | None = None
        for part in (self.commands, self.clock, self.swing, self.stance, self.spine):
            part.reset()

    def torques(self, state: RobotState) -> np.ndarray:
        dt = 0.0 if self._t_prev is None else state.t - self._t_prev
        self._t_prev = state.t
        commands = self.commands
        commands.update(state, dt)
        phase = self.clock.update(dt, commands.vx)
        frames = self.kin.evaluate_at(state.base_rot, state.base_pos, state.q)
        self.swing.update(state, frames.feet, phase, commands.vx, commands.wz, commands.yaw)
        forces = self.stance.update(state, frames.feet, self.swing.footholds, phase.phi, commands)
        # the Jacobians (a kernel's) and the MPC's forces are C-contiguous
        tau = stance_torques_kernel(frames.jac, forces, phase.stance)
        tau[SPINE] = 0.0
        self.swing.torques_into(state, phase, frames, tau)
        if not self.strategy.locks_spine:
            tau[SPINE] = self.spine.torques(state, phase.phi, frames.jac, forces)
        return tau

    def telemetry(self) -> dict[str, float]:
        """The commands after their ramps and the FL phase (timings stay out: a run log is reproducible)."""
        return {"cmd_vx": self.commands.vx, "cmd_wz": self.commands.wz, "phase": self.clock.phi}
