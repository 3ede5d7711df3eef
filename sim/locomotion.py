"""The walking, trotting and turning controller: phase clock, swing legs, MPC stance forces.

Each control step (200 Hz): ramp the commands, advance the phase clock, plan
each swing foot's Bezier arc to its Raibert foothold and track it with joint PD
on the inverse kinematics, solve the RF-MPC for the stance forces and map them
to joint torques with tau = -J^T f. The spine follows its strategy with PD plus
the feed-forward torque it needs to carry the stance feet's forces; the fixed
strategy has the world lock it instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from sim.gait import GaitSpec, PhaseClock, contact_schedule, gait_table, leg_phases, parse_gait
from sim.kinematics import Kinematics, composite_body, cross3, solve3, spine_inertia_shares, stance_torques
from sim.model import ACTUATED, LEGS, SPINE_JOINTS, RobotModel
from sim.mpc import GRAVITY, MpcParams, MpcProblem, RigidBody, StanceMpc, com_motion
from sim.reference import CommandedPose, heading, horizon_reference, ramp
from sim.rotation import exp_so3
from sim.state import RobotState
from sim.strategies import Strategy
from sim.swing import SwingParams, bezier, plan_footholds
from spinestudy.errors import SpineStudyError
from spinestudy.tomlfile import read_validated, reject_unknown_keys

LOCOMOTION_FILE = Path(__file__).parent / "config" / "locomotion.toml"
_SPINE = np.array([ACTUATED.index(name) for name in SPINE_JOINTS])
_TABLES = ("swing", "swing_pd", "mpc")


@dataclass(frozen=True)
class SwingGains:
    """Joint PD that tracks the swing arc, shaped by the leg's inertia: tau = M0 (wn² e + 2 zeta wn ė).

    M0 is the leg's joint-space inertia (roll, pitch, knee) at mid-swing, so every direction of the
    leg gets the same natural frequency and damping ratio; docs/control.md explains why diagonal
    gains chattered under the 5 ms torque hold.
    """

    natural_frequency_radps: float
    damping_ratio: float
    touchdown_progress: float  # from this share of the swing on, a foot that touches the ground is held there


@dataclass(frozen=True)
class LocomotionParams:
    height_m: float
    neutral_front_m: tuple[float, float]  # front feet's neutral foothold: x ahead of the base, |y|
    neutral_rear_m: tuple[float, float]  # rear feet's: x behind the base, |y|
    accel_mps2: float
    yaw_accel_radps2: float
    leash_m: float
    leash_rad: float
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
    top = {k: v for k, v in raw.items() if k not in _TABLES}
    mpc = MpcParams(**_numbers(MpcParams, raw.get("mpc", {}), f"{source} [mpc]"))
    if len(mpc.q_x) != 12 or len(mpc.q_u) != 3:
        raise SpineStudyError(f"{source} [mpc]: q_x needs 12 weights (r, v, eta, omega) and q_u 3 (fx, fy, fz)")
    if not (mpc.dt_s > 0 and 0 < mpc.decay <= 1 and mpc.mu > 0 and mpc.fz_max_factor > 0):
        raise SpineStudyError(f"{source} [mpc]: dt_s, mu and fz_max_factor must be positive and decay in (0, 1]")
    swing_pd = SwingGains(**_numbers(SwingGains, raw.get("swing_pd", {}), f"{source} [swing_pd]"))
    if not (swing_pd.natural_frequency_radps > 0 and swing_pd.damping_ratio > 0 and swing_pd.touchdown_progress <= 1):
        raise SpineStudyError(
            f"{source} [swing_pd]: natural_frequency_radps and damping_ratio must be positive, touchdown_progress in [0, 1]"
        )
    return LocomotionParams(
        **_numbers(LocomotionParams, top, source, skip=_TABLES),
        swing=SwingParams(**_numbers(SwingParams, raw.get("swing", {}), f"{source} [swing]")),
        swing_pd=swing_pd,
        mpc=mpc,
    )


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


def _numbers(cls: type, table: dict[str, Any], where: str, skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """Fields of a dataclass of non-negative finite numbers (and tuples of them) from a TOML table.

    The field's annotation says the shape: `int`, `float`, `tuple[float, float]` (that
    many values) or `tuple[float, ...]` (any number).
    """
    wanted = {f.name: f for f in fields(cls) if f.name not in skip}
    reject_unknown_keys(table, wanted, where)
    values: dict[str, Any] = {}
    for name, spec in wanted.items():
        if name not in table:
            raise SpineStudyError(f"{where}: missing '{name}'")
        value = table[name]
        items = value if isinstance(value, list) else [value]
        if any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0 for v in items):
            raise SpineStudyError(f"{where}: '{name}' must be non-negative finite number(s), not {value!r}")
        if "tuple" in str(spec.type):
            size = str(spec.type).count("float")
            if not isinstance(value, list) or (size > 1 and len(value) != size):
                raise SpineStudyError(f"{where}: '{name}' must be a list of {size if size > 1 else 'n'} numbers")
            values[name] = tuple(float(v) for v in value)
        elif spec.type == "int":
            if not isinstance(value, int) or value < 1:
                raise SpineStudyError(f"{where}: '{name}' must be a positive integer, not {value!r}")
            values[name] = value
        else:
            values[name] = float(value)
    return values


class LocomotionController:
    """Implements sim.control.Controller for walk, trot and turn."""

    def __init__(
        self,
        model: RobotModel,
        gait: GaitSpec,
        cmd_vx: float,
        cmd_wz: float,
        strategy: Strategy,
        params: LocomotionParams | None = None,
    ) -> None:
        self.params = params or load_locomotion_params()
        self.gait = gait
        self.strategy = strategy
        self.target_vx, self.target_wz = float(cmd_vx), float(cmd_wz)
        self.locked_joints: tuple[str, ...] = SPINE_JOINTS if strategy.locks_spine else ()
        self.kin = Kinematics(model)
        mass, self._com_base, inertia = composite_body(model, model.standing_pose())
        self.body = RigidBody(mass, inertia)
        self._spine_shares = spine_inertia_shares(model, model.standing_pose())
        self.mpc = StanceMpc(self.params.mpc, self.body)
        self._swing = self.params.swing
        _, hips, _ = self.kin.evaluate(np.eye(4), model.standing_pose())
        (fx, fy), (rx, ry) = self.params.neutral_front_m, self.params.neutral_rear_m
        neutral = np.array([[fx, fy, 0.0], [fx, -fy, 0.0], [-rx, ry, 0.0], [-rx, -ry, 0.0]])
        neutral[:, 2] = -(self.params.height_m - model.foot_radius)
        self.neutral_feet = neutral  # (4, 3) base frame: the original's neutral footholds, on the ground
        self._swing_kp, self._swing_kd = self._swing_gains(model, hips)
        self.clock = PhaseClock(gait)
        self.vx = self.wz = 0.0
        self._t_prev: float | None = None
        self._pose: CommandedPose | None = None
        self._was_stance = np.ones(4, dtype=bool)
        self._liftoff = np.zeros((4, 3))
        self._landed: list[np.ndarray | None] = [None] * 4  # where an early-touching swing foot is held
        self._footholds = np.zeros((4, 3))
        self._forces = np.zeros((4, 3))
        self._forces[:, 2] = mass * -GRAVITY[2] / 4

    def torques(self, state: RobotState) -> np.ndarray:
        dt = 0.0 if self._t_prev is None else state.t - self._t_prev
        self._t_prev = state.t
        p = self.params
        self.vx = ramp(self.vx, self.target_vx, p.accel_mps2, dt)
        self.wz = ramp(self.wz, self.target_wz, p.yaw_accel_radps2, dt)
        yaw = heading(state.base_rot)
        if self._pose is None:
            self._pose = CommandedPose(state.base_pos[:2], yaw, p.leash_m, p.leash_rad)
        self._pose.advance(self.vx, self.wz, dt, state.base_pos[:2], yaw)
        phi = self.clock.advance(dt, self.vx)

        feet, hips, jac = self.kin.evaluate(state.base_pose, state.q)
        phases = leg_phases(phi, self.gait)
        duty = self.gait.duty_at(self.vx)
        stance = phases < duty
        lifting = self._was_stance & ~stance
        self._liftoff[lifting] = feet[lifting]
        for leg in np.flatnonzero(lifting).tolist():
            self._landed[leg] = None
        self._was_stance = stance

        swing_s = self.gait.swing_at(self.vx)
        progress = np.clip((phases - duty) / (1.0 - duty), 0.0, 1.0)
        self._plan_footholds(state, yaw, (1.0 - progress) * swing_s, ~stance)

        forces = self._stance_forces(state, feet, phi)
        tau = stance_torques(jac, np.where(stance[:, None], forces, 0.0))
        tau[_SPINE] = 0.0
        for leg in np.flatnonzero(~stance).tolist():
            cols = self.kin.leg_columns(leg)
            tau[cols] = self._swing_torque(state, leg, feet[leg], hips[leg], jac[leg], progress[leg], swing_s)
        if not self.strategy.locks_spine:
            tau[_SPINE] = self._spine_torque(state, phi, jac, forces)
        return tau

    def _plan_footholds(self, state: RobotState, yaw: float, remaining_s: np.ndarray, swinging: np.ndarray) -> None:
        """World touchdown points of the swing legs: the hip's neutral foothold where the hip will be
        at touchdown, plus the Raibert offset (sim.swing.plan_footholds)."""
        plan_footholds(
            self._footholds, swinging, remaining_s, self._liftoff, self.neutral_feet, state.base_pos, state.base_vel,
            float(state.base_omega[2]), yaw, self.vx, self.wz, self.gait.stance_at(self.vx), self._swing,
        )  # fmt: skip

    def _stance_forces(self, state: RobotState, feet: np.ndarray, phi: float) -> np.ndarray:
        mp = self.params.mpc
        R = state.base_rot
        com, com_vel, omega_body = com_motion(R, state.base_pos, state.base_vel, state.base_omega, self._com_base)
        if not self.strategy.locks_spine:
            # the MPC's body is the whole trunk, not the light centre link between the spine joints:
            # turn the base's attitude and rate by the inertia-weighted spine angles and rates
            R = R @ exp_so3(self._spine_shares.T @ state.q[_SPINE])
            omega_body = omega_body + self._spine_shares.T @ state.dq[_SPINE]
        schedule = contact_schedule(phi, self.gait, self.vx, mp.horizon, mp.dt_s)
        planned_feet = np.where(schedule[0][:, None], feet, self._footholds)
        assert self._pose is not None  # update() sets it before it asks for forces
        reference = horizon_reference(
            self._pose, self.vx, self.wz, self.params.height_m, self._com_base, R, mp.horizon, mp.dt_s
        )
        problem = MpcProblem(R, com, com_vel, omega_body, planned_feet - com, schedule, reference, self._forces)
        self._forces = self.mpc.solve(problem)
        return self._forces

    def _swing_gains(self, model: RobotModel, hips: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Per leg, the 3x3 stiffness and damping wn² M0 and 2 zeta wn M0, M0 the leg's inertia at mid-swing
        (the neutral foothold raised by the arc's peak lift; the inertia hardly changes over a swing)."""
        gains = self.params.swing_pd
        wn, zeta = gains.natural_frequency_radps, gains.damping_ratio
        peak = bezier(np.zeros(3), np.zeros(3), 0.41, self._swing)[0][2]
        kp, kd = [], []
        for leg, name in enumerate(LEGS):
            foot = self.neutral_feet[leg] + np.array([0.0, 0.0, peak])
            q = model.standing_pose()
            q[self.kin.leg_columns(leg)] = self.kin.inverse(leg, hips[leg][:3, :3].T @ (foot - hips[leg][:3, 3]))[0]
            inertia = model.joint_inertia(q, tuple(f"{name}_{j}" for j in ("roll", "pitch", "knee")))
            kp.append(wn * wn * inertia)
            kd.append(2.0 * zeta * wn * inertia)
        return kp, kd

    def _swing_torque(
        self,
        state: RobotState,
        leg: int,
        foot: np.ndarray,
        hip: np.ndarray,
        jac: np.ndarray,
        progress: float,
        swing_s: float,
    ) -> np.ndarray:
        late = progress >= self.params.swing_pd.touchdown_progress
        if late and state.contacts[leg] and self._landed[leg] is None:
            self._landed[leg] = foot.copy()  # landed early: hold it there, do not drag it along the rest of the arc
        if self._landed[leg] is not None:
            target, d_target = self._landed[leg], np.zeros(3)
        else:
            target, d_target = bezier(self._liftoff[leg], self._footholds[leg], progress, self._swing)
            if state.contacts[leg] and not late:  # still touching at lift-off: rise clear before moving on
                rise = target[2] - self._liftoff[leg][2]
                target, d_target = self._liftoff[leg] + (0.0, 0.0, rise), d_target * (0.0, 0.0, 1.0)
        foot_hip = hip[:3, :3].T @ (target - hip[:3, 3])
        q_des, _ = self.kin.inverse(leg, foot_hip)
        cols = self.kin.leg_columns(leg)
        # joint velocity that moves the foot along the arc relative to the base and the spine, both moving
        carried = state.base_vel + cross3(state.base_omega, target - state.base_pos) + jac[:, _SPINE] @ state.dq[_SPINE]
        dq_des = solve3(jac[:, cols], d_target / swing_s - carried)
        if dq_des is None:  # a straight leg: no feed-forward velocity
            dq_des = np.zeros(3)
        tau: np.ndarray = self._swing_kp[leg] @ (q_des - state.q[cols]) + self._swing_kd[leg] @ (dq_des - state.dq[cols])
        return tau

    def _spine_torque(self, state: RobotState, phi: float, jac: np.ndarray, forces: np.ndarray) -> np.ndarray:
        neutral = self.neutral_feet
        command = self.strategy.command(phi, state, state.feet_in_base(), neutral)
        in_contact = np.where(state.contacts[:, None], forces, 0.0)
        feed_forward = stance_torques(jac, in_contact)[_SPINE]
        theta, dtheta = state.q[_SPINE], state.dq[_SPINE]
        tau: np.ndarray = command.kp * (command.target - theta) - command.kd * dtheta + feed_forward
        return tau

    def telemetry(self) -> dict[str, float]:
        """The commands after their ramps and the FL phase (timings stay out: a run log is reproducible)."""
        return {"cmd_vx": self.vx, "cmd_wz": self.wz, "phase": self.clock.phi}
