"""The robot as data: links, joints and shapes read from `sim/robot/ester.toml`.

One description feeds the DART simulation (through `RobotModel.to_urdf`), the
controllers' kinematics (`link_poses`) and the renderer's geometry (`Link.shapes`),
so the three can never disagree. Pure numpy: no simulator here.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path
from typing import Annotated, Any, Literal
from xml.sax.saxutils import quoteattr

import numpy as np
from pydantic import Field, model_validator

from sim.control.rotation import hat, matrix_to_rpy, rpy_to_matrix, transform
from spinestudy.config import Bool, ConfigModel, Float, Int, Positive, Str, parse_config
from spinestudy.errors import SpineStudyError
from spinestudy.tomlfile import read_toml

ROBOT_FILE = Path(__file__).parents[1] / "robot" / "ester.toml"


class Leg(IntEnum):
    """A leg, typed: its value is its index in every per-leg (4, ...) array, in LEGS order."""

    FL = 0
    FR = 1
    RL = 2
    RR = 3

    @property
    def key(self) -> str:
        """The leg's name in joint, link and log column names: "fl"."""
        return self.name.lower()


LEGS = tuple(leg.key for leg in Leg)  # ("fl", "fr", "rl", "rr")
SPINE_JOINTS = ("spine_front_pitch", "spine_front_yaw", "spine_rear_pitch", "spine_rear_yaw")
LEG_JOINTS = tuple(f"{leg}_{j}" for leg in LEGS for j in ("roll", "pitch", "knee"))
ACTUATED = SPINE_JOINTS + LEG_JOINTS

SHAPE_KINDS = {"box": 3, "cylinder": 2, "sphere": 1}  # kind -> number of size values


@dataclass(frozen=True)
class Shape:
    """A primitive: box full extents (lx, ly, lz), cylinder (radius, length) along z, sphere (radius,)."""

    kind: str
    size: tuple[float, ...]
    origin: np.ndarray  # 4x4 shape frame in the link frame
    part: str  # the renderer colours by part
    collides: bool = True  # False: visual only (thighs and shanks, so only feet meet the ground)


@dataclass(frozen=True)
class Link:
    name: str
    mass: float
    com: np.ndarray  # (3,) in the link frame
    inertia: np.ndarray  # (3, 3) about the COM, link axes
    shapes: tuple[Shape, ...]


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str  # "revolute" | "fixed"
    parent: str
    child: str
    origin: np.ndarray  # 4x4 child frame at q = 0 in the parent frame
    axis: np.ndarray  # (3,) unit, child frame
    lower: float
    upper: float
    effort: float  # Nm at the joint
    velocity: float  # rad/s at the joint
    gear_ratio: int  # motor turns per joint turn (power model)
    damping: float = 0.0  # Nm s/rad viscous joint damping


class RobotModel:
    """Kinematic tree of the robot; joints are ordered parents before children."""

    def __init__(
        self,
        links: dict[str, Link],
        joints: tuple[Joint, ...],
        root: str,
        foot_radius: float,
        standing: dict[str, float],
    ) -> None:
        self.links = links
        self.joints = joints
        self.root = root
        self.feet = {leg: f"{leg}_foot" for leg in LEGS}
        self.foot_radius = foot_radius
        self._standing_table = dict(standing)
        self.total_mass = float(sum(link.mass for link in links.values()))
        self._standing = np.array([standing.get(name, 0.0) for name in ACTUATED])
        self._by_name = {joint.name: joint for joint in joints}
        self._actuated = tuple(self._by_name[name] for name in ACTUATED)
        self._q_index = {name: i for i, name in enumerate(ACTUATED)}
        by_child = {joint.child: joint for joint in joints}
        self._paths: dict[str, tuple[Joint, ...]] = {}
        for name in links:
            path, link = [], name
            while link != root:
                path.append(by_child[link])
                link = by_child[link].parent
            self._paths[name] = tuple(reversed(path))
        self._hats = [hat(joint.axis) for joint in joints]
        self._hats_squared = [K @ K for K in self._hats]
        self._masses = np.array([link.mass for link in links.values()])
        # (16, n_links): 1 where the link moves with the actuated joint (is in its subtree)
        self._subtrees = np.array(
            [[joint.name in {j.name for j in self._paths[n]} for n in links] for joint in self._actuated], dtype=float
        )

        # (16,) per-joint arrays, ACTUATED order, read-only
        self.lower_limits, self.upper_limits, self.effort_limits, self.velocity_limits, self.gear_ratios = (
            _frozen([getattr(j, field) for j in self._actuated])
            for field in ("lower", "upper", "effort", "velocity", "gear_ratio")
        )

    def joint(self, name: str) -> Joint:
        return self._by_name[name]

    def with_link(self, link: Link) -> RobotModel:
        """A copy with one link (matched by name) replaced, e.g. a different inertial."""
        if link.name not in self.links:
            raise SpineStudyError(f"the robot has no link {link.name!r}")
        links = {name: link if name == link.name else old for name, old in self.links.items()}
        return RobotModel(links, self.joints, self.root, self.foot_radius, self._standing_table)

    def standing_pose(self) -> np.ndarray:
        """Joint angles (16,) the original world nodes start from."""
        return self._standing.copy()

    def link_poses(self, base: np.ndarray, q: np.ndarray) -> dict[str, np.ndarray]:
        """World 4x4 pose of every link frame, given the base pose (4x4) and joint angles (16,)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (len(ACTUATED),):
            raise ValueError(f"q must have shape ({len(ACTUATED)},), got {q.shape}")
        poses = {self.root: np.asarray(base, dtype=float)}
        for joint, K, K2 in zip(self.joints, self._hats, self._hats_squared, strict=True):
            T = poses[joint.parent] @ joint.origin
            if joint.kind == "revolute":
                angle = q[self._q_index[joint.name]]
                motion = np.eye(4)
                motion[:3, :3] += np.sin(angle) * K + (1.0 - np.cos(angle)) * K2  # Rodrigues, unit axis
                T = T @ motion
            poses[joint.child] = T
        return poses

    def foot_positions(self, base: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Foot sphere centres (4, 3) in the frame `base` is given in, LEGS order."""
        poses = self.link_poses(base, q)
        return np.array([poses[self.feet[leg]][:3, 3] for leg in LEGS])

    def point_jacobian(
        self,
        base: np.ndarray,
        q: np.ndarray,
        link: str,
        point: np.ndarray | None = None,
        poses: dict[str, np.ndarray] | None = None,
    ) -> np.ndarray:
        """d(point position)/dq (3, 16) in the frame `base` is given in; `point` in link coordinates.

        Column j is axis_j x (p - p_j) for joints on the path from the root to `link`, zero otherwise.
        Pass `poses` (from `link_poses(base, q)`) to reuse them across several links.
        """
        poses = self.link_poses(base, q) if poses is None else poses
        local = np.zeros(3) if point is None else np.asarray(point, dtype=float)
        p = poses[link][:3, :3] @ local + poses[link][:3, 3]
        J = np.zeros((3, len(ACTUATED)))
        path = [j for j in self._paths[link] if j.kind == "revolute"]
        if path:
            axes = np.array([poses[j.child][:3, :3] @ j.axis for j in path])
            origins = np.array([poses[j.child][:3, 3] for j in path])
            J[:, [self._q_index[j.name] for j in path]] = np.cross(axes, p - origins).T
        return J

    def joint_inertia(self, q: np.ndarray, joints: tuple[str, ...]) -> np.ndarray:
        """Joint-space inertia matrix (n, n) of `joints` (a chain, parent first) at q, everything else held.

        M = sum over the links the chain moves of m Jvᵀ Jv + Jwᵀ I Jw, with Jv the link COM's
        Jacobian and Jw the rotation axes of the chain's joints above the link.
        """
        poses = self.link_poses(np.eye(4), q)
        columns = [self._q_index[name] for name in joints]
        axes = {name: poses[self.joint(name).child][:3, :3] @ self.joint(name).axis for name in joints}
        M = np.zeros((len(joints), len(joints)))
        for name, link in self.links.items():
            above = {j.name for j in self._paths[name]}
            if joints[0] not in above:
                continue
            Jv = self.point_jacobian(np.eye(4), q, name, link.com, poses)[:, columns]
            Jw = np.column_stack([axes[j] if j in above else np.zeros(3) for j in joints])
            R = poses[name][:3, :3]
            M += link.mass * Jv.T @ Jv + Jw.T @ (R @ link.inertia @ R.T) @ Jw
        return M

    def mass_jacobian(self, q: np.ndarray, joints: tuple[str, ...]) -> np.ndarray:
        """Sum of m Jv (3, n) over the links the chain `joints` (parent first) moves, base frame at q: the chain's
        mass times its COM's Jacobian, so Gᵀ a is the torque that carries the chain's links along at acceleration a."""
        poses = self.link_poses(np.eye(4), q)
        columns = [self._q_index[name] for name in joints]
        G = np.zeros((3, len(joints)))
        for name, link in self.links.items():
            if joints[0] in {j.name for j in self._paths[name]}:
                G += link.mass * self.point_jacobian(np.eye(4), q, name, link.com, poses)[:, columns]
        return G

    def com(self, base: np.ndarray, q: np.ndarray, poses: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """Whole-robot centre of mass (3,) in the frame `base` is given in."""
        poses = self.link_poses(base, q) if poses is None else poses
        com: np.ndarray = self._masses @ self._link_coms(poses) / self.total_mass
        return com

    def gravity_torques(
        self, base: np.ndarray, q: np.ndarray, gravity: np.ndarray, poses: dict[str, np.ndarray] | None = None
    ) -> np.ndarray:
        """Joint torques (16,) that hold every link still against `gravity` (given in the frame of `base`)
        with the base held: minus the moment of each joint's subtree weight about its axis."""
        poses = self.link_poses(base, q) if poses is None else poses
        weighted = self._subtrees @ (self._masses[:, None] * self._link_coms(poses))  # (16, 3) sum of m·c
        subtree_mass = self._subtrees @ self._masses
        axes = np.array([poses[j.child][:3, :3] @ j.axis for j in self._actuated])
        origins = np.array([poses[j.child][:3, 3] for j in self._actuated])
        moments = np.cross(weighted - subtree_mass[:, None] * origins, np.asarray(gravity, dtype=float))
        torques: np.ndarray = -np.einsum("ij,ij->i", axes, moments)
        return torques

    def _link_coms(self, poses: dict[str, np.ndarray]) -> np.ndarray:
        """(n_links, 3) link COMs, `links` order."""
        return np.array([poses[name][:3, :3] @ link.com + poses[name][:3, 3] for name, link in self.links.items()])

    def to_urdf(self) -> str:
        """The URDF DART loads: generated here so it never drifts from the description."""
        lines = ['<?xml version="1.0"?>', '<robot name="ester">']
        for link in self.links.values():
            lines += _urdf_link(link)
        for joint in self.joints:
            lines += _urdf_joint(joint)
        lines.append("</robot>")
        return "\n".join(lines) + "\n"


def _frozen(values: list[float]) -> np.ndarray:
    array = np.array(values, dtype=float)
    array.flags.writeable = False
    return array


def _num(values: Any) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(values))


def _urdf_origin(T: np.ndarray) -> str:
    return f'<origin xyz="{_num(T[:3, 3])}" rpy="{_num(matrix_to_rpy(T[:3, :3]))}"/>'


def _urdf_geometry(shape: Shape) -> str:
    if shape.kind == "box":
        return f'<box size="{_num(shape.size)}"/>'
    if shape.kind == "cylinder":
        return f'<cylinder radius="{_num(shape.size[0])}" length="{_num(shape.size[1])}"/>'
    return f'<sphere radius="{_num(shape.size[0])}"/>'


def _urdf_link(link: Link) -> list[str]:
    inertia = link.inertia
    lines = [
        f"  <link name={quoteattr(link.name)}>",
        "    <inertial>",
        f'      <origin xyz="{_num(link.com)}" rpy="0 0 0"/>',
        f'      <mass value="{_num(link.mass)}"/>',
        f'      <inertia ixx="{_num(inertia[0, 0])}" iyy="{_num(inertia[1, 1])}" izz="{_num(inertia[2, 2])}" '
        f'ixy="{_num(inertia[0, 1])}" ixz="{_num(inertia[0, 2])}" iyz="{_num(inertia[1, 2])}"/>',
        "    </inertial>",
    ]
    for shape in link.shapes:
        geometry = f"      {_urdf_origin(shape.origin)}\n      <geometry>{_urdf_geometry(shape)}</geometry>"
        lines += ["    <visual>", geometry, "    </visual>"]
        if shape.collides:
            lines += ["    <collision>", geometry, "    </collision>"]
    lines.append("  </link>")
    return lines


def _urdf_joint(joint: Joint) -> list[str]:
    lines = [
        f"  <joint name={quoteattr(joint.name)} type={quoteattr(joint.kind)}>",
        f"    <parent link={quoteattr(joint.parent)}/>",
        f"    <child link={quoteattr(joint.child)}/>",
        f"    {_urdf_origin(joint.origin)}",
    ]
    if joint.kind == "revolute":
        lines += [
            f'    <axis xyz="{_num(joint.axis)}"/>',
            f'    <limit lower="{_num(joint.lower)}" upper="{_num(joint.upper)}" '
            f'effort="{_num(joint.effort)}" velocity="{_num(joint.velocity)}"/>',
            f'    <dynamics damping="{_num(joint.damping)}" friction="0.0"/>',
        ]
    lines.append("  </joint>")
    return lines


Vector3 = tuple[Float, Float, Float]


class ShapeTable(ConfigModel):
    kind: Literal["box", "cylinder", "sphere"]
    size_m: tuple[Positive, ...]  # box (lx, ly, lz), cylinder (radius, length), sphere (radius,)
    xyz_m: Vector3  # in the link frame
    rpy_rad: Vector3 = (0.0, 0.0, 0.0)
    part: Literal["trunk", "leg", "foot", "head"]
    collides: Bool = True

    @model_validator(mode="after")
    def _size(self) -> ShapeTable:
        if len(self.size_m) != SHAPE_KINDS[self.kind]:
            raise ValueError(f"a {self.kind} needs {SHAPE_KINDS[self.kind]} size values, got {list(self.size_m)}")
        return self


class LinkTable(ConfigModel):
    name: Str
    mass_kg: Positive  # DART needs it positive
    com_m: Vector3  # link frame
    com_rpy_rad: Vector3 = (0.0, 0.0, 0.0)  # the inertial frame in the link frame
    inertia_kgm2: tuple[Float, Float, Float, Float, Float, Float]  # ixx, iyy, izz, ixy, ixz, iyz
    shapes: tuple[ShapeTable, ...] = ()


class JointTable(ConfigModel):
    name: Str
    kind: Literal["revolute", "fixed"]
    parent: Str
    child: Str
    xyz_m: Vector3  # the child frame at q = 0 in the parent frame
    rpy_rad: Vector3 = (0.0, 0.0, 0.0)
    axis: Vector3 | None = None  # unit, child frame; revolute joints only (as the rest below)
    lower_rad: Float | None = None
    upper_rad: Float | None = None
    effort_nm: Positive | None = None
    velocity_radps: Positive | None = None
    gear_ratio: Annotated[Int, Field(ge=1)] | None = None  # motor turns per joint turn
    damping_nms_per_rad: Annotated[Float, Field(ge=0.0)] = 0.0

    @model_validator(mode="after")
    def _revolute(self) -> JointTable:
        limits = (self.axis, self.lower_rad, self.upper_rad, self.effort_nm, self.velocity_radps, self.gear_ratio)
        if self.kind == "revolute" and any(value is None for value in limits):
            raise ValueError(
                f"revolute joint {self.name!r} needs axis, lower_rad, upper_rad, effort_nm, "
                "velocity_radps and gear_ratio"
            )
        return self


class RobotSection(ConfigModel):
    name: Str
    root: Str
    foot_radius_m: Positive = 0.015


class RobotFile(ConfigModel):
    """sim/robot/ester.toml."""

    robot: RobotSection
    standing_pose_rad: dict[Str, Float] = Field(default_factory=dict)  # unlisted actuated joints start at 0
    links: tuple[LinkTable, ...]
    joints: tuple[JointTable, ...]


def _frame(xyz: tuple[float, float, float], rpy: tuple[float, float, float]) -> np.ndarray:
    return transform(rpy_to_matrix(*np.asarray(rpy, dtype=float)), np.asarray(xyz, dtype=float))


def _shape(table: ShapeTable) -> Shape:
    return Shape(table.kind, table.size_m, _frame(table.xyz_m, table.rpy_rad), table.part, table.collides)


def _link(table: LinkTable) -> Link:
    ixx, iyy, izz, ixy, ixz, iyz = table.inertia_kgm2
    inertia_local = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    R = rpy_to_matrix(*np.asarray(table.com_rpy_rad, dtype=float))
    inertia = R @ inertia_local @ R.T
    if np.min(np.linalg.eigvalsh(inertia)) <= 0:
        raise SpineStudyError(f"link {table.name!r}: inertia is not positive definite")
    shapes = tuple(map(_shape, table.shapes))
    return Link(table.name, table.mass_kg, np.asarray(table.com_m, dtype=float), inertia, shapes)


def _joint(table: JointTable) -> Joint:
    where = f"joint {table.name!r}"
    origin = _frame(table.xyz_m, table.rpy_rad)
    if table.kind == "fixed":
        return Joint(table.name, table.kind, table.parent, table.child, origin, np.zeros(3), 0.0, 0.0, 0.0, 0.0, 1)
    lower, upper, effort, velocity = table.lower_rad, table.upper_rad, table.effort_nm, table.velocity_radps
    assert table.axis is not None and lower is not None and upper is not None  # JointTable checked these
    assert effort is not None and velocity is not None and table.gear_ratio is not None
    axis = np.asarray(table.axis, dtype=float)
    if not math.isclose(float(np.linalg.norm(axis)), 1.0, rel_tol=1e-9):
        raise SpineStudyError(f"{where}: axis must be a unit vector, got {axis.tolist()}")
    if not lower < upper:
        raise SpineStudyError(f"{where}: lower limit {lower} must be below upper limit {upper}")
    return Joint(
        table.name,
        table.kind,
        table.parent,
        table.child,
        origin,
        axis,
        lower,
        upper,
        effort,
        velocity,
        table.gear_ratio,
        table.damping_nms_per_rad,
    )


def parse_robot(raw: dict[str, Any], source: str = "robot description") -> RobotModel:
    """Build and validate a RobotModel from the parsed TOML tables."""
    description = parse_config(raw, RobotFile, source)
    try:
        links = {link.name: link for link in map(_link, description.links)}
        joints = tuple(map(_joint, description.joints))
    except SpineStudyError as err:
        raise SpineStudyError(f"{source}: {err}") from None
    root = description.robot.root
    if root not in links:
        raise SpineStudyError(f"{source}: root link {root!r} is not defined")
    placed = {root}
    for joint in joints:
        if joint.parent not in placed:
            raise SpineStudyError(f"{source}: joint {joint.name!r} comes before its parent link {joint.parent!r}")
        if joint.child not in links or joint.child in placed:
            raise SpineStudyError(f"{source}: joint {joint.name!r} has an unknown or repeated child {joint.child!r}")
        placed.add(joint.child)
    if placed != set(links):
        raise SpineStudyError(f"{source}: links not attached by any joint: {sorted(set(links) - placed)}")
    revolute = [j.name for j in joints if j.kind == "revolute"]
    if sorted(revolute) != sorted(ACTUATED):
        raise SpineStudyError(f"{source}: revolute joints must be exactly {ACTUATED}, got {revolute}")
    missing_feet = [f"{leg}_foot" for leg in LEGS if f"{leg}_foot" not in links]
    if missing_feet:
        raise SpineStudyError(f"{source}: missing foot links {missing_feet}")
    standing = dict(description.standing_pose_rad)
    unknown = sorted(set(standing) - set(ACTUATED))
    if unknown:
        raise SpineStudyError(f"{source}: standing_pose_rad names unknown joints {unknown}")
    return RobotModel(links, joints, root, description.robot.foot_radius_m, standing)


def read_robot(path: Path) -> RobotModel:
    """Read a robot description file; a missing or malformed file is a SpineStudyError."""
    return parse_robot(read_toml(path, "robot description"), str(path))


@functools.cache
def load_robot() -> RobotModel:
    """The packaged ESTER model (cached: it is immutable)."""
    return read_robot(ROBOT_FILE)
