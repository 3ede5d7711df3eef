"""Leg kinematics from the robot model: FK through the spine, foot Jacobians, analytic IK.

Every offset is read from `sim.control.model` (nothing is typed in twice). Each leg's
chain runs base -> spine pitch -> spine yaw -> hip mount -> roll -> pitch -> knee
-> foot, so the hip frames move with the spine. A leg's "hip frame" is the roll
joint's frame at zero roll; IK works in it.

Sign convention: f is the force the ground exerts ON the foot (as in `RobotState.grf`
and the MPC). To make the ground push with f, the leg pushes the ground with -f, so
the joint torques are tau = -J^T f with J the foot's linear Jacobian (world axes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sim.control.jit import kernel, plain
from sim.control.model import ACTUATED, LEGS, SPINE_JOINTS, Joint, Leg, Link, RobotModel
from sim.control.rotation import cross3_into, hat, matmul3_into
from spinestudy.errors import SpineStudyError

_TOL = 1e-9
_AXIS_SKEW = np.array([hat(e) for e in np.eye(3)])  # hat() of the unit x, y and z axes
_AXIS_SKEW_SQ = _AXIS_SKEW @ _AXIS_SKEW
_ALL_FEET = np.ones(len(LEGS), dtype=bool)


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


class LegFrames(NamedTuple):
    """Kinematics.evaluate's result, per leg in LEGS order, world: what the controller's parts share each step."""

    feet: np.ndarray  # (4, 3)
    hips: np.ndarray  # (4, 4, 4) hip frames
    jac: np.ndarray  # (4, 3, 16) foot Jacobians


class Kinematics:
    """Forward kinematics, foot Jacobians and IK for the four legs of one robot model."""

    def __init__(self, model: RobotModel) -> None:
        self.model = model
        by_child = {joint.child: joint for joint in model.joints}
        index = {name: i for i, name in enumerate(ACTUATED)}
        # per joint (fixed ones folded into the next): origin rotation, translation, q index or -1, axis index
        chains: list[list[tuple[np.ndarray, np.ndarray, int, int]]] = []
        hip_depths: list[int] = []  # position in the chain of the roll joint
        geometry = []
        standing = model.standing_pose()
        for leg in LEGS:
            joints: list[Joint] = []
            link = model.feet[leg]
            while link != model.root:
                joints.append(by_child[link])
                link = joints[-1].parent
            joints.reverse()
            chain, names = [], []
            pending = np.eye(4)  # fixed joints fold into the next joint's origin
            for j in joints:
                origin = pending @ j.origin
                if j.kind == "fixed" and j is not joints[-1]:
                    pending = origin
                    continue
                pending = np.eye(4)
                qi, axis = (index[j.name], _axis_index(j)) if j.kind == "revolute" else (-1, 0)
                chain.append((origin[:3, :3], origin[:3, 3], qi, axis))
                names.append(j.name)
            chains.append(chain)
            hip_depths.append(names.index(f"{leg}_roll"))
            geometry.append(_leg_geometry(model, leg, np.sign(standing[index[f"{leg}_knee"]])))
        # per leg (4, 5): what the compiled IK (`leg_inverse`) needs, in its order
        self.ik_geometry = np.array([(g.lateral_m, g.thigh_m, g.shank_m, g.pitch_zero, g.knee_sign) for g in geometry])
        self._layers = plain(_stack_chains(chains, hip_depths, len(ACTUATED)))
        self._leg_columns = [np.array([index[f"{leg}_{j}"] for j in ("roll", "pitch", "knee")]) for leg in LEGS]

    def leg_columns(self, leg: Leg) -> np.ndarray:
        """Indices (3,) of a leg's roll, pitch and knee in ACTUATED order."""
        return self._leg_columns[leg]

    def evaluate(self, base: np.ndarray, q: np.ndarray) -> LegFrames:
        """Feet (4, 3), hip frames (4, 4, 4) and foot Jacobians (4, 3, 16), all world.

        The Jacobian column of joint j is axis_j x (p_foot - p_j): how fast the foot
        moves per rad/s of that joint with the base held still.
        """
        return self.evaluate_at(base[:3, :3], base[:3, 3], q)

    def evaluate_at(self, rot: np.ndarray, pos: np.ndarray, q: np.ndarray) -> LegFrames:
        """`evaluate` for a base attitude (3, 3) and position (3,), without building the 4x4."""
        # a kernel returns a plain tuple for less than a NamedTuple costs to box
        return LegFrames(
            *_leg_kinematics(
                np.ascontiguousarray(rot, dtype=float),
                np.ascontiguousarray(pos, dtype=float),
                np.ascontiguousarray(q, dtype=float),
                self._layers,
            )
        )

    def rotation_axes(self, base: np.ndarray, q: np.ndarray, leg: Leg) -> np.ndarray:
        """World axes (3, 16) of the joints between the base and the leg's foot (zero columns for the others):
        the foot's angular velocity is the base's plus this times dq (a landed foot rolls with it)."""
        return _leg_axes(
            np.ascontiguousarray(base[:3, :3], dtype=float),
            np.ascontiguousarray(q, dtype=float),
            self._layers,
            int(leg),
        )

    def inverse(self, leg: Leg, foot_hip: np.ndarray) -> tuple[np.ndarray, bool]:
        """Roll, pitch, knee (3,) putting the foot at `foot_hip` (hip frame); False if out of reach.

        Out of reach the nearest reachable pose in the same direction is returned.
        """
        q = np.empty(3)
        reachable = leg_inverse(np.asarray(foot_hip, dtype=float), self.ik_geometry[leg], q)
        return q, reachable


class _Layers(NamedTuple):
    """The four leg chains stacked by depth (they have the same joint layout), for the kernels."""

    origin_R: np.ndarray  # (depth, 4, 3, 3) origin rotation of each leg's joint at that depth
    rotates: np.ndarray  # (depth,) bool: False where every origin rotation is the identity (skipped)
    origin_p: np.ndarray  # (depth, 4, 3) origin translation
    joint_q: np.ndarray  # (depth, 4) index into q of a revolute joint, -1 for a fixed one
    axis: np.ndarray  # (depth,) the joint's axis: 0, 1, 2 for x, y, z
    hip_depth: int  # the depth of the roll joint, whose frame is the hip frame
    n_joints: int  # the columns of a foot Jacobian (ACTUATED)


def _stack_chains(
    chains: list[list[tuple[np.ndarray, np.ndarray, int, int]]], hip_depths: list[int], n_joints: int
) -> _Layers:
    shapes = {tuple((qi >= 0, axis) for _, _, qi, axis in chain) for chain in chains}
    if len(shapes) != 1 or len(set(hip_depths)) != 1:
        raise SpineStudyError("kinematics expects the four leg chains to have the same joint layout")
    depths = range(len(chains[0]))
    origin_R = np.array([[chain[depth][0] for chain in chains] for depth in depths])
    return _Layers(
        origin_R=origin_R,
        rotates=np.array([not np.allclose(R, np.eye(3)) for R in origin_R]),
        origin_p=np.array([[chain[depth][1] for chain in chains] for depth in depths]),
        joint_q=np.array([[chain[depth][2] for chain in chains] for depth in depths], dtype=np.int64),
        axis=np.array([chains[0][depth][3] for depth in depths], dtype=np.int64),
        hip_depth=hip_depths[0],
        n_joints=n_joints,
    )


@kernel
def _leg_kinematics(
    rot: np.ndarray, pos: np.ndarray, q: np.ndarray, layers: _Layers
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Kinematics.evaluate: walk each leg's chain from the base, joint rotation I + sin K + (1 - cos) K^2.

    In place on scratch arrays: at this size allocating the intermediate results costs more than the arithmetic.
    """
    layers = _Layers(*layers)
    origin_R, rotates, origin_p, joint_q, axis = (
        layers.origin_R,
        layers.rotates,
        layers.origin_p,
        layers.joint_q,
        layers.axis,
    )
    hip_depth, n_joints = layers.hip_depth, layers.n_joints
    depths = origin_p.shape[0]
    feet = np.empty((4, 3))
    hips = np.zeros((4, 4, 4))
    jac = np.zeros((4, 3, n_joints))
    axes, points = np.empty((depths, 3)), np.empty((depths, 3))
    R, product, rotation = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    p = np.empty(3)
    for leg in range(4):
        R[:] = rot
        p[:] = pos
        for depth in range(depths):
            offset = origin_p[depth, leg]
            for i in range(3):
                p[i] += R[i, 0] * offset[0] + R[i, 1] * offset[1] + R[i, 2] * offset[2]
            if rotates[depth]:
                matmul3_into(R, origin_R[depth, leg], product)
                R[:] = product
            if depth == hip_depth:
                hips[leg, :3, :3] = R
                hips[leg, :3, 3] = p
                hips[leg, 3, 3] = 1.0
            qi = joint_q[depth, leg]
            if qi >= 0:
                _turn_about(R, axis[depth], q[qi], rotation, product)
                axes[depth] = R[:, axis[depth]]
                points[depth] = p
        feet[leg] = p
        for depth in range(depths):
            qi = joint_q[depth, leg]
            if qi >= 0:
                cross3_into(axes[depth], p - points[depth], jac[leg, :, qi])
    return feet, hips, jac


@kernel
def _turn_about(R: np.ndarray, axis: int, angle: float, rotation: np.ndarray, product: np.ndarray) -> None:
    """R = R @ Rot(axis, angle) in place (Rodrigues on a unit axis); `rotation` and `product` are scratch."""
    sin, one_minus_cos = np.sin(angle), 1.0 - np.cos(angle)
    skew, skew_sq = _AXIS_SKEW[axis], _AXIS_SKEW_SQ[axis]
    for i in range(3):
        for j in range(3):
            rotation[i, j] = (1.0 if i == j else 0.0) + sin * skew[i, j] + one_minus_cos * skew_sq[i, j]
    matmul3_into(R, rotation, product)
    R[:] = product


@kernel
def leg_inverse(foot_hip: np.ndarray, geometry: np.ndarray, q: np.ndarray) -> bool:
    """Kinematics.inverse into `q` (3,), for one leg's row of `Kinematics.ik_geometry`; False if out of reach."""
    lateral, L1, L2, pitch_zero, knee_sign = geometry[0], geometry[1], geometry[2], geometry[3], geometry[4]
    x, y, z = foot_hip[0], foot_hip[1], foot_hip[2]
    reachable = True
    radial_sq = y * y + z * z - lateral**2
    if radial_sq <= 0.0:
        radial_sq, reachable = 0.0, False
    z_rolled = -math.sqrt(radial_sq)  # the foot is below the hip
    roll = math.atan2(z, y) - math.atan2(z_rolled, lateral)
    cos_knee = (x * x + z_rolled * z_rolled - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
    if not -1.0 <= cos_knee <= 1.0:
        cos_knee, reachable = min(max(cos_knee, -1.0), 1.0), False
    knee = knee_sign * math.acos(cos_knee)
    # (-x, -z) = r (sin theta, cos theta) = r (sin(a + gamma), cos(a + gamma)), a = pitch_zero + pitch
    gamma = math.atan2(L2 * math.sin(knee), L1 + L2 * math.cos(knee))
    q[0] = (roll + math.pi) % (2.0 * math.pi) - math.pi
    q[1] = math.atan2(-x, -z_rolled) - gamma - pitch_zero
    q[2] = knee
    return reachable


@kernel
def _leg_axes(base_R: np.ndarray, q: np.ndarray, layers: _Layers, leg: int) -> np.ndarray:
    """Kinematics.rotation_axes: the rotations of _leg_kinematics' chain walk for one leg."""
    layers = _Layers(*layers)
    origin_R, rotates, joint_q, axis = layers.origin_R, layers.rotates, layers.joint_q, layers.axis
    n_joints = layers.n_joints
    axes = np.zeros((3, n_joints))
    R, product, rotation = base_R.copy(), np.empty((3, 3)), np.empty((3, 3))
    for depth in range(origin_R.shape[0]):
        if rotates[depth]:
            matmul3_into(R, origin_R[depth, leg], product)
            R[:] = product
        qi = joint_q[depth, leg]
        if qi >= 0:
            _turn_about(R, axis[depth], q[qi], rotation, product)
            axes[:, qi] = R[:, axis[depth]]
    return axes


def _leg_geometry(model: RobotModel, leg: str, knee_sign: float) -> _LegGeometry:
    """Check the leg has the planar roll-pitch-knee layout the analytic IK assumes, and read it."""
    roll, pitch, knee = (model.joint(f"{leg}_{j}") for j in ("roll", "pitch", "knee"))
    foot = next(j for j in model.joints if j.child == model.feet[leg])
    t_pitch, t_knee, t_foot = pitch.origin[:3, 3], knee.origin[:3, 3], foot.origin[:3, 3]
    R_pitch = pitch.origin[:3, :3]
    layout_ok = (
        _axis_index(roll) == 0
        and _axis_index(pitch) == 1
        and _axis_index(knee) == 1
        and abs(t_pitch[0]) < _TOL
        and abs(t_pitch[2]) < _TOL
        and abs(t_knee[0]) < _TOL
        and np.allclose(t_foot[:2], 0.0, atol=_TOL)
        and np.allclose(knee.origin[:3, :3], np.eye(3))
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


def stance_torques(jacobians: np.ndarray, forces: np.ndarray, pushing: np.ndarray | None = None) -> np.ndarray:
    """Joint torques (16,) that make the ground exert `forces` (4, 3) on the feet: tau = -sum J_i^T f_i,
    over the feet `pushing` (4,) bool only (default all).

    The spine columns of J give the spine feed-forward: the torque the spine joints
    need to carry the feet's forces with the trunk rigid.
    """
    return stance_torques_kernel(
        np.ascontiguousarray(jacobians, dtype=float),
        np.ascontiguousarray(forces, dtype=float),
        _ALL_FEET if pushing is None else pushing,
    )


@kernel
def stance_torques_kernel(jacobians: np.ndarray, forces: np.ndarray, pushing: np.ndarray) -> np.ndarray:
    """stance_torques inside a kernel (jacobians and forces C-contiguous); one BLAS product, as numpy's."""
    pushed = np.zeros((4, 3))
    for leg in range(4):
        if pushing[leg]:
            pushed[leg] = forces[leg]
    tau: np.ndarray = -(pushed.reshape(-1) @ jacobians.reshape(-1, jacobians.shape[2]))
    return tau


def composite_body(model: RobotModel, q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, COM (base frame) and inertia about the COM (base axes) of the whole robot frozen at q."""
    mass, com, inertia, _ = _inertia_about_com(model, q, model.links)
    return mass, com, inertia


def spine_inertia_shares(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """(4, 3) per spine joint: its axis (base frame) scaled by the share of the whole robot's
    inertia about that axis that the joint moves.

    Turning a spine joint by dθ turns the robot's locked-inertia ("average") attitude by about
    share · dθ about the axis, so sum_j shares_j θ_j is how far the trunk as a whole is rotated
    from the base link, and sum_j shares_j dθ_j how fast.
    """
    _, com, inertia, poses = _inertia_about_com(model, q, model.links)
    children: dict[str, list[str]] = {}
    for joint in model.joints:
        children.setdefault(joint.parent, []).append(joint.child)
    shares = np.zeros((len(SPINE_JOINTS), 3))
    for i, name in enumerate(SPINE_JOINTS):
        joint = model.joint(name)
        subtree, stack = [], [joint.child]
        while stack:
            link = stack.pop()
            subtree.append(link)
            stack.extend(children.get(link, []))
        axis = poses[joint.child][:3, :3] @ joint.axis
        moved = _inertia_about_com(model, q, {k: model.links[k] for k in subtree}, com)[2]
        shares[i] = axis * (axis @ moved @ axis) / (axis @ inertia @ axis)
    return shares


def _inertia_about_com(
    model: RobotModel, q: np.ndarray, links: dict[str, Link], about: np.ndarray | None = None
) -> tuple[float, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Mass, COM, inertia (about `about`, default their own COM) of some links frozen at q, base frame."""
    poses = model.link_poses(np.eye(4), q)
    mass = float(sum(link.mass for link in links.values()))
    coms = {name: poses[name][:3, :3] @ link.com + poses[name][:3, 3] for name, link in links.items()}
    com = sum(link.mass * coms[name] for name, link in links.items()) / mass
    centre = com if about is None else about
    inertia = np.zeros((3, 3))
    for name, link in links.items():
        R = poses[name][:3, :3]
        r = coms[name] - centre
        inertia += R @ link.inertia @ R.T + link.mass * (r @ r * np.eye(3) - np.outer(r, r))
    return mass, com, inertia, poses
