"""Standing in place: the controller every run starts with and the `stand` gait.

Two parts, both torque commands:
- a joint PD toward a posture whose feet sit under the hips at the commanded
  height (solved once by inverse kinematics on the model);
- stance forces: the base wrench that carries m·g and holds the base pose is
  split over the feet in contact (minimum-norm forces that produce it about the
  COM) and mapped to joint torques with τ = Jᵀ(−f), f being the force the ground
  must push on each foot with.
Pure numpy on `RobotModel`; gains come from `sim/config/stand.toml`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import Field

from sim.control.model import ACTUATED, LEGS, RobotModel
from sim.control.rotation import hat, log_so3, matrix_to_rpy, rpy_to_matrix
from sim.control.state import RobotState
from spinestudy.config import ConfigModel, Float, NonNegative, parse_config
from spinestudy.constants import GRAVITY_MPS2
from spinestudy.errors import SpineStudyError
from spinestudy.tomlfile import read_validated

STAND_FILE = Path(__file__).parents[1] / "config" / "stand.toml"
GRAVITY_VECTOR = np.array([0.0, 0.0, -GRAVITY_MPS2])
HEIGHT_RATE_M_S = 0.1  # how fast the base height target moves from landing to height_m
_IK_TOLERANCE_M = 1e-9


PerAxis = tuple[NonNegative, NonNegative, NonNegative]


class GroupGains(ConfigModel):
    """One gain per joint group; every joint of a group gets its group's."""

    spine: NonNegative
    roll: NonNegative
    pitch: NonNegative
    knee: NonNegative

    def per_joint(self) -> np.ndarray:
        """(16,) ACTUATED order."""
        return np.array([getattr(self, _group(name)) for name in ACTUATED], dtype=float)


class JointGains(ConfigModel):
    kp: GroupGains  # Nm/rad
    kd: GroupGains  # Nm s/rad


class BaseGains(ConfigModel):
    kp_pos: PerAxis  # N/m, world x, y, z
    kd_pos: PerAxis  # N s/m
    kp_rot: PerAxis  # Nm/rad, roll, pitch, yaw
    kd_rot: PerAxis  # Nm s/rad


class StandTable(ConfigModel):
    """sim/config/stand.toml."""

    height_m: Annotated[Float, Field(gt=0.1, lt=0.3)]
    joint: JointGains
    base: BaseGains


@dataclass(frozen=True)
class StandGains:
    height_m: float
    joint_kp: np.ndarray  # (16,) Nm/rad, ACTUATED order
    joint_kd: np.ndarray  # (16,) Nm s/rad
    kp_pos: np.ndarray  # (3,) N/m
    kd_pos: np.ndarray  # (3,) N s/m
    kp_rot: np.ndarray  # (3,) Nm/rad
    kd_rot: np.ndarray  # (3,) Nm s/rad


def _group(joint: str) -> str:
    return "spine" if joint.startswith("spine") else joint.split("_")[1]


def read_stand_file(path: Path = STAND_FILE) -> dict[str, Any]:
    """The raw stand table (what a run records and hashes), validated."""
    return read_validated(path, "stand gains", parse_stand_gains)


def parse_stand_gains(raw: dict[str, Any], source: str) -> StandGains:
    """Typed gains from the raw table; errors name the source and the key."""
    table = parse_config(raw, StandTable, source)
    base = table.base
    return StandGains(
        height_m=table.height_m,
        joint_kp=table.joint.kp.per_joint(),
        joint_kd=table.joint.kd.per_joint(),
        kp_pos=np.array(base.kp_pos),
        kd_pos=np.array(base.kd_pos),
        kp_rot=np.array(base.kp_rot),
        kd_rot=np.array(base.kd_rot),
    )


def load_stand_gains(path: Path = STAND_FILE) -> StandGains:
    return parse_stand_gains(read_stand_file(path), str(path))


def standing_posture(model: RobotModel, height_m: float) -> np.ndarray:
    """Joint angles (16,) with the spine straight and each foot at its standing-pose x, y
    in the base frame and at z = −(height − foot radius): the feet on the ground under a level base."""
    q = model.standing_pose()
    base = np.eye(4)
    targets = model.foot_positions(base, q)
    targets[:, 2] = -(height_m - model.foot_radius)
    for i, leg in enumerate(LEGS):
        columns = [ACTUATED.index(f"{leg}_{j}") for j in ("roll", "pitch", "knee")]
        for _ in range(50):
            error = targets[i] - model.foot_positions(base, q)[i]
            if np.linalg.norm(error) < _IK_TOLERANCE_M:
                break
            J = model.point_jacobian(base, q, model.feet[leg])[:, columns]
            q[columns] += np.linalg.solve(J, error)
        else:
            raise SpineStudyError(f"no standing posture reaches height {height_m} m with leg {leg}")
    return q


def stance_forces(feet: np.ndarray, com: np.ndarray, force: np.ndarray, moment: np.ndarray) -> np.ndarray:
    """Minimum-norm ground forces (n, 3) on feet at `feet` (n, 3) whose sum is `force` and
    whose moment about `com` is `moment`."""
    A = np.vstack([np.hstack([np.eye(3)] * len(feet)), np.hstack([hat(p - com) for p in feet])])
    f, *_ = np.linalg.lstsq(A, np.concatenate([force, moment]), rcond=None)
    forces: np.ndarray = f.reshape(-1, 3)
    return forces


class StandController:
    """Holds the base level at the commanded height over where it first touched down.

    The joint PD target follows the stance feet: each step, one Newton step of leg
    inverse kinematics moves it toward the angles that put the desired base pose
    over the actual footholds, so the joint PD and the stance forces agree.
    """

    def __init__(self, model: RobotModel, gains: StandGains, locked_joints: tuple[str, ...] = ()) -> None:
        self.model = model
        self.gains = gains
        self.locked_joints = locked_joints
        self.posture = standing_posture(model, gains.height_m)
        self._target_q = self.posture.copy()
        self._start_q = model.standing_pose()  # held until touchdown
        self._hold: tuple[np.ndarray, float, float, float] | None = None  # landing x, y, yaw, z, t
        self._leg_columns = [[ACTUATED.index(f"{leg}_{j}") for j in ("roll", "pitch", "knee")] for leg in LEGS]

    def target_base_pose(self, t: float) -> np.ndarray | None:
        """The world 4x4 base pose to hold at time t, None until all four feet have touched down.

        After landing the height target moves to `height_m` at `HEIGHT_RATE_M_S` rather
        than stepping, so the stance forces never ask for a jump.
        """
        if self._hold is None:
            return None
        xy, yaw, z_land, t_land = self._hold
        travel = HEIGHT_RATE_M_S * max(t - t_land, 0.0)
        z = z_land - float(np.clip(z_land - self.gains.height_m, -travel, travel))
        T = np.eye(4)
        T[:3, :3] = rpy_to_matrix(0.0, 0.0, yaw)
        T[:3, 3] = [xy[0], xy[1], z]
        return T

    def torques(self, state: RobotState) -> np.ndarray:
        g = self.gains
        if state.contacts.all() and self._hold is None:  # landed on all four feet: hold that pose
            yaw = float(matrix_to_rpy(state.base_rot)[2])
            self._hold = (state.base_pos[:2].copy(), yaw, float(state.base_pos[2]), state.t)
            self._target_q = self._start_q.copy()  # IK tracking starts from the landing posture
        target = self.target_base_pose(state.t)
        base = state.base_pose
        poses = self.model.link_poses(base, state.q)
        legs = np.flatnonzero(state.contacts)
        weight = self.model.total_mass * GRAVITY_MPS2
        if target is None:  # landing: each foot down takes a quarter of the weight, no pose control yet
            tau: np.ndarray = g.joint_kp * (self._start_q - state.q) - g.joint_kd * state.dq
            forces = np.tile([0.0, 0.0, weight / len(LEGS)], (legs.size, 1))
        else:
            self._track_footholds(state, target)
            tau = g.joint_kp * (self._target_q - state.q) - g.joint_kd * state.dq
            if legs.size == 0:  # bounced off the ground: nothing to push against
                return tau
            tau += self.model.gravity_torques(base, state.q, GRAVITY_VECTOR, poses)
            force = (
                weight * np.array([0.0, 0.0, 1.0])
                + g.kp_pos * (target[:3, 3] - state.base_pos)
                - g.kd_pos * state.base_vel
            )
            rotation_error = log_so3(target[:3, :3].T @ state.base_rot)
            moment = state.base_rot @ (-g.kp_rot * rotation_error - g.kd_rot * (state.base_rot.T @ state.base_omega))
            forces = stance_forces(state.foot_pos[legs], self.model.com(base, state.q, poses), force, moment)
        for leg, f in zip(legs, forces, strict=True):
            tau -= self.model.point_jacobian(base, state.q, self.model.feet[LEGS[leg]], poses=poses).T @ f
        return tau

    def _track_footholds(self, state: RobotState, target: np.ndarray) -> None:
        poses = self.model.link_poses(target, self._target_q)
        for leg in np.flatnonzero(state.contacts):
            foot = self.model.feet[LEGS[leg]]
            columns = self._leg_columns[leg]
            J = self.model.point_jacobian(target, self._target_q, foot, poses=poses)[:, columns]
            error = state.foot_pos[leg] - poses[foot][:3, 3]
            step = np.linalg.solve(J, error)
            self._target_q[columns] = np.clip(
                self._target_q[columns] + step,
                self.model.lower_limits[columns],
                self.model.upper_limits[columns],
            )

    def telemetry(self) -> dict[str, float]:
        return {"cmd_vx": 0.0, "cmd_wz": 0.0, "phase": 0.0}
