"""Leg kinematics from the robot model: FK through the spine, foot Jacobians, analytic IK.

Every offset is read from `sim.model` (nothing is typed in twice). Each leg's
chain runs base -> spine pitch -> spine yaw -> hip mount -> roll -> pitch -> knee
-> foot, so the hip frames move with the spine. A leg's "hip frame" is the roll
joint's frame at zero roll; IK works in it.

Sign convention: f is the force the ground exerts ON the foot (as in `RobotState.grf`
and the MPC). To make the ground push with f, the leg pushes the ground with -f, so
the joint torques are tau = -J^T f with J the foot's linear Jacobian (world axes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.model import ACTUATED, LEGS, Joint, RobotModel
from sim.rotation import rot_x, rot_y, rot_z
from spinestudy.errors import SpineStudyError

_ROTATIONS = {0: rot_x, 1: rot_y, 2: rot_z}
_TOL = 1e-9


@dataclass(frozen=True)
class _LegGeometry:
    """The numbers the analytic IK needs, in the hip frame (roll joint, zero roll)."""

    lateral_m: float  # y of the foot in the rolled hip frame (pitch + knee offsets)
    thigh_m: float
    shank_m: float
    pitch_zero: float  # rotation about y of the thigh frame at zero pitch
    knee_sign: float  # the knee bends to this side (the standing pose's sign)


def _axis_index(joint: Joint) -> int:
    index = int(np.argmax(np.abs(joint.axis)))
    if not np.isclose(joint.axis[index], 1.0):
        raise SpineStudyError(f"joint {joint.name}: kinematics expects a positive unit x, y or z axis")
    return index


class Kinematics:
    """Forward kinematics, foot Jacobians and IK for the four legs of one robot model."""

    def __init__(self, model: RobotModel) -> None:
        self.model = model
        by_child = {joint.child: joint for joint in model.joints}
        index = {name: i for i, name in enumerate(ACTUATED)}
        self._chains: list[list[tuple[np.ndarray, int, int]]] = []  # (origin, q index or -1, axis index)
        self._hip_depth: list[int] = []  # position in the chain of the roll joint
        geometry = []
        standing = model.standing_pose()
        for leg in LEGS:
            joints: list[Joint] = []
            link = model.feet[leg]
            while link != model.root:
                joints.append(by_child[link])
                link = joints[-1].parent
            joints.reverse()
            chain = [
                (j.origin, index[j.name] if j.kind == "revolute" else -1, _axis_index(j) if j.kind == "revolute" else 0)
                for j in joints
            ]
            self._chains.append(chain)
            self._hip_depth.append([j.name for j in joints].index(f"{leg}_roll"))
            geometry.append(_leg_geometry(model, leg, np.sign(standing[index[f"{leg}_knee"]])))
        self._geometry = tuple(geometry)
        self._leg_columns = [np.array([index[f"{leg}_{j}"] for j in ("roll", "pitch", "knee")]) for leg in LEGS]

    def leg_columns(self, leg: int) -> np.ndarray:
        """Indices (3,) of a leg's roll, pitch and knee in ACTUATED order."""
        return self._leg_columns[leg]

    def evaluate(self, base: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Feet (4, 3), hip frames (4, 4, 4) and foot Jacobians (4, 3, 16), all world.

        The Jacobian column of joint j is axis_j x (p_foot - p_j): how fast the foot
        moves per rad/s of that joint with the base held still.
        """
        feet = np.zeros((4, 3))
        hips = np.zeros((4, 4, 4))
        jac = np.zeros((4, 3, len(ACTUATED)))
        for leg, chain in enumerate(self._chains):
            T = base
            axes, points, cols = [], [], []
            for depth, (origin, qi, axis) in enumerate(chain):
                T = T @ origin
                if depth == self._hip_depth[leg]:
                    hips[leg] = T
                if qi >= 0:
                    R = np.eye(4)
                    R[:3, :3] = _ROTATIONS[axis](q[qi])
                    T = T @ R
                    axes.append(T[:3, axis])
                    points.append(T[:3, 3])
                    cols.append(qi)
            feet[leg] = T[:3, 3]
            jac[leg][:, cols] = np.cross(np.array(axes), feet[leg] - np.array(points)).T
        return feet, hips, jac

    def inverse(self, leg: int, foot_hip: np.ndarray) -> tuple[np.ndarray, bool]:
        """Roll, pitch, knee (3,) putting the foot at `foot_hip` (hip frame); False if out of reach.

        Out of reach the nearest reachable pose in the same direction is returned.
        """
        g = self._geometry[leg]
        x, y, z = foot_hip
        reachable = True
        radial_sq = y * y + z * z - g.lateral_m**2
        if radial_sq <= 0.0:
            radial_sq, reachable = 0.0, False
        z_rolled = -np.sqrt(radial_sq)  # the foot is below the hip
        roll = np.arctan2(z, y) - np.arctan2(z_rolled, g.lateral_m)
        L1, L2 = g.thigh_m, g.shank_m
        cos_knee = (x * x + z_rolled * z_rolled - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
        if not -1.0 <= cos_knee <= 1.0:
            cos_knee, reachable = float(np.clip(cos_knee, -1.0, 1.0)), False
        knee = g.knee_sign * np.arccos(cos_knee)
        # (-x, -z) = r (sin theta, cos theta) = r (sin(a + gamma), cos(a + gamma)), a = pitch_zero + pitch
        gamma = np.arctan2(L2 * np.sin(knee), L1 + L2 * np.cos(knee))
        pitch = np.arctan2(-x, -z_rolled) - gamma - g.pitch_zero
        roll = (roll + np.pi) % (2.0 * np.pi) - np.pi
        return np.array([roll, pitch, knee]), reachable


def _leg_geometry(model: RobotModel, leg: str, knee_sign: float) -> _LegGeometry:
    """Check the leg has the planar roll-pitch-knee layout the analytic IK assumes, and read it."""
    roll, pitch, knee = (model.joint(f"{leg}_{j}") for j in ("roll", "pitch", "knee"))
    foot = next(j for j in model.joints if j.child == model.feet[leg])
    t_pitch, t_knee, t_foot = pitch.origin[:3, 3], knee.origin[:3, 3], foot.origin[:3, 3]
    R_pitch = pitch.origin[:3, :3]
    layout_ok = (
        _axis_index(roll) == 0 and _axis_index(pitch) == 1 and _axis_index(knee) == 1
        and abs(t_pitch[0]) < _TOL and abs(t_pitch[2]) < _TOL and abs(t_knee[0]) < _TOL
        and np.allclose(t_foot[:2], 0.0, atol=_TOL) and np.allclose(knee.origin[:3, :3], np.eye(3))
        and np.isclose(R_pitch[1, 1], 1.0)
    )
    if not layout_ok:
        raise SpineStudyError(f"leg {leg}: the analytic IK needs a roll (x) - pitch (y) - knee (y) leg")
    return _LegGeometry(
        lateral_m=float(t_pitch[1] + t_knee[1]),
        thigh_m=float(-t_knee[2]),
        shank_m=float(-t_foot[2]),
        pitch_zero=float(np.arctan2(R_pitch[0, 2], R_pitch[0, 0])),
        knee_sign=float(knee_sign) or 1.0,
    )


def stance_torques(jacobians: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """Joint torques (16,) that make the ground exert `forces` (4, 3) on the feet: tau = -sum J_i^T f_i.

    The spine columns of J give the spine feed-forward: the torque the spine joints
    need to carry the feet's forces with the trunk rigid.
    """
    return -np.einsum("lij,li->j", jacobians, forces)


def composite_body(model: RobotModel, q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, COM (base frame) and inertia about the COM (base axes) of the whole robot frozen at q."""
    poses = model.link_poses(np.eye(4), q)
    mass = model.total_mass
    coms = {name: poses[name][:3, :3] @ link.com + poses[name][:3, 3] for name, link in model.links.items()}
    com = sum(link.mass * coms[name] for name, link in model.links.items()) / mass
    inertia = np.zeros((3, 3))
    for name, link in model.links.items():
        R = poses[name][:3, :3]
        r = coms[name] - com
        inertia += R @ link.inertia @ R.T + link.mass * (r @ r * np.eye(3) - np.outer(r, r))
    return mass, com, inertia
