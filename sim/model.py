"""The robot as data: links, joints and shapes read from `sim/robot/ester.toml`.

One description feeds the DART simulation (through `RobotModel.to_urdf`), the
controllers' kinematics (`link_poses`) and the renderer's geometry (`Link.shapes`),
so the three can never disagree. Pure numpy: no simulator here.
"""

from __future__ import annotations

import functools
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

from sim.rotation import axis_angle, matrix_to_rpy, rpy_to_matrix, transform
from spinestudy.errors import SpineStudyError

ROBOT_FILE = Path(__file__).parent / "robot" / "ester.toml"

LEGS = ("fl", "fr", "rl", "rr")
SPINE_JOINTS = ("spine_front_pitch", "spine_front_yaw", "spine_rear_pitch", "spine_rear_yaw")
LEG_JOINTS = tuple(f"{leg}_{j}" for leg in LEGS for j in ("roll", "pitch", "knee"))
ACTUATED = SPINE_JOINTS + LEG_JOINTS

SHAPE_KINDS = {"box": 3, "cylinder": 2, "sphere": 1}  # kind -> number of size values
PARTS = ("trunk", "leg", "foot", "head")
JOINT_KINDS = ("revolute", "fixed")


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
        self.total_mass = float(sum(link.mass for link in links.values()))
        self._standing = np.array([standing.get(name, 0.0) for name in ACTUATED])
        self._by_name = {joint.name: joint for joint in joints}
        self._actuated = tuple(self._by_name[name] for name in ACTUATED)
        self._q_index = {name: i for i, name in enumerate(ACTUATED)}

    def joint(self, name: str) -> Joint:
        return self._by_name[name]

    @property
    def lower_limits(self) -> np.ndarray:
        return np.array([j.lower for j in self._actuated])

    @property
    def upper_limits(self) -> np.ndarray:
        return np.array([j.upper for j in self._actuated])

    @property
    def effort_limits(self) -> np.ndarray:
        return np.array([j.effort for j in self._actuated])

    @property
    def velocity_limits(self) -> np.ndarray:
        return np.array([j.velocity for j in self._actuated])

    @property
    def gear_ratios(self) -> np.ndarray:
        return np.array([j.gear_ratio for j in self._actuated])

    def standing_pose(self) -> np.ndarray:
        """Joint angles (16,) the original world nodes start from."""
        return self._standing.copy()

    def link_poses(self, base: np.ndarray, q: np.ndarray) -> dict[str, np.ndarray]:
        """World 4x4 pose of every link frame, given the base pose (4x4) and joint angles (16,)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (len(ACTUATED),):
            raise ValueError(f"q must have shape ({len(ACTUATED)},), got {q.shape}")
        poses = {self.root: np.asarray(base, dtype=float)}
        for joint in self.joints:
            T = poses[joint.parent] @ joint.origin
            if joint.kind == "revolute":
                T = T @ transform(axis_angle(joint.axis, q[self._q_index[joint.name]]), np.zeros(3))
            poses[joint.child] = T
        return poses

    def foot_positions(self, base: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Foot sphere centres (4, 3) in the frame `base` is given in, LEGS order."""
        poses = self.link_poses(base, q)
        return np.array([poses[self.feet[leg]][:3, 3] for leg in LEGS])

    def to_urdf(self) -> str:
        """The URDF DART loads: generated here so it never drifts from the description."""
        lines = ['<?xml version="1.0"?>', '<robot name="ester">']
        for link in self.links.values():
            lines += _urdf_link(link)
        for joint in self.joints:
            lines += _urdf_joint(joint)
        lines.append("</robot>")
        return "\n".join(lines) + "\n"


def _num(values: Any) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(values))


def _urdf_origin(T: np.ndarray) -> str:
    return f'<origin xyz="{_num(T[:3, 3])}" rpy="{_num(matrix_to_rpy(T[:3, :3]))}"/>'


def _urdf_geometry(shape: Shape) -> str:
    if shape.kind == "box":
        return f'<box size="{_num(shape.size)}"/>'
    if shape.kind == "cylinder":
        return f'<cylinder radius="{shape.size[0]!r}" length="{shape.size[1]!r}"/>'
    return f'<sphere radius="{shape.size[0]!r}"/>'


def _urdf_link(link: Link) -> list[str]:
    I = link.inertia
    lines = [
        f"  <link name={quoteattr(link.name)}>",
        "    <inertial>",
        f'      <origin xyz="{_num(link.com)}" rpy="0 0 0"/>',
        f'      <mass value="{link.mass!r}"/>',
        f'      <inertia ixx="{I[0, 0]!r}" iyy="{I[1, 1]!r}" izz="{I[2, 2]!r}" '
        f'ixy="{I[0, 1]!r}" ixz="{I[0, 2]!r}" iyz="{I[1, 2]!r}"/>',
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
            f'    <limit lower="{joint.lower!r}" upper="{joint.upper!r}" '
            f'effort="{joint.effort!r}" velocity="{joint.velocity!r}"/>',
            f'    <dynamics damping="{joint.damping!r}" friction="0.0"/>',
        ]
    lines.append("  </joint>")
    return lines


def _vector(raw: dict[str, Any], key: str, n: int, where: str, default: list[float] | None = None) -> np.ndarray:
    value = raw.get(key, default)
    if value is None:
        raise SpineStudyError(f"{where}: missing '{key}'")
    array = np.asarray(value, dtype=float)
    if array.shape != (n,) or not np.all(np.isfinite(array)):
        raise SpineStudyError(f"{where}: '{key}' must be {n} finite numbers, got {value!r}")
    return array


def _frame(raw: dict[str, Any], where: str) -> np.ndarray:
    xyz = _vector(raw, "xyz", 3, where)
    rpy = _vector(raw, "rpy", 3, where, default=[0.0, 0.0, 0.0])
    return transform(rpy_to_matrix(*rpy), xyz)


def _parse_shape(raw: dict[str, Any], where: str) -> Shape:
    kind = raw.get("kind")
    if kind not in SHAPE_KINDS:
        raise SpineStudyError(f"{where}: shape kind must be one of {sorted(SHAPE_KINDS)}, got {kind!r}")
    size = _vector(raw, "size", SHAPE_KINDS[kind], where)
    if np.any(size <= 0):
        raise SpineStudyError(f"{where}: shape size must be positive, got {size.tolist()}")
    part = raw.get("part")
    if part not in PARTS:
        raise SpineStudyError(f"{where}: shape part must be one of {PARTS}, got {part!r}")
    return Shape(kind, tuple(float(s) for s in size), _frame(raw, where), part, bool(raw.get("collides", True)))


def _parse_link(raw: dict[str, Any]) -> Link:
    name = str(raw.get("name", "?"))
    where = f"link {name!r}"
    mass = float(raw.get("mass", 0.0))
    if not mass > 0:
        raise SpineStudyError(f"{where}: mass must be positive (DART needs it), got {mass}")
    ixx, iyy, izz, ixy, ixz, iyz = _vector(raw, "inertia", 6, where)
    inertia_local = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    R = rpy_to_matrix(*_vector(raw, "com_rpy", 3, where, default=[0.0, 0.0, 0.0]))
    inertia = R @ inertia_local @ R.T
    if np.min(np.linalg.eigvalsh(inertia)) <= 0:
        raise SpineStudyError(f"{where}: inertia is not positive definite")
    shapes = tuple(_parse_shape(s, where) for s in raw.get("shapes", []))
    return Link(name, mass, _vector(raw, "com", 3, where), inertia, shapes)


def _parse_joint(raw: dict[str, Any]) -> Joint:
    name = str(raw.get("name", "?"))
    where = f"joint {name!r}"
    kind = raw.get("kind")
    if kind not in JOINT_KINDS:
        raise SpineStudyError(f"{where}: kind must be one of {JOINT_KINDS}, got {kind!r}")
    origin = _frame(raw, where)
    if kind == "fixed":
        return Joint(name, kind, str(raw["parent"]), str(raw["child"]), origin, np.zeros(3), 0.0, 0.0, 0.0, 0.0, 1)
    axis = _vector(raw, "axis", 3, where)
    if not math.isclose(float(np.linalg.norm(axis)), 1.0, rel_tol=1e-9):
        raise SpineStudyError(f"{where}: axis must be a unit vector, got {axis.tolist()}")
    lower, upper = float(raw["lower"]), float(raw["upper"])
    if not lower < upper:
        raise SpineStudyError(f"{where}: lower limit {lower} must be below upper limit {upper}")
    effort, velocity, gear = float(raw["effort"]), float(raw["velocity"]), int(raw["gear_ratio"])
    if effort <= 0 or velocity <= 0 or gear < 1:
        raise SpineStudyError(f"{where}: effort, velocity and gear_ratio must be positive")
    return Joint(
        name, kind, str(raw["parent"]), str(raw["child"]), origin, axis,
        lower, upper, effort, velocity, gear, float(raw.get("damping", 0.0)),
    )


def parse_robot(raw: dict[str, Any], source: str = "robot description") -> RobotModel:
    """Build and validate a RobotModel from the parsed TOML tables."""
    try:
        robot = raw["robot"]
        links = {link.name: link for link in map(_parse_link, raw["links"])}
        joints = tuple(map(_parse_joint, raw["joints"]))
    except (KeyError, TypeError, ValueError) as err:
        raise SpineStudyError(f"{source}: malformed robot description ({type(err).__name__}: {err})") from err
    root = robot.get("root")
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
    standing = {str(k): float(v) for k, v in raw.get("standing_pose", {}).items()}
    unknown = sorted(set(standing) - set(ACTUATED))
    if unknown:
        raise SpineStudyError(f"{source}: standing_pose names unknown joints {unknown}")
    return RobotModel(links, joints, root, float(robot.get("foot_radius", 0.015)), standing)


def read_robot(path: Path) -> RobotModel:
    """Read a robot description file; a missing or malformed file is a SpineStudyError."""
    try:
        raw = tomllib.loads(Path(path).read_text())
    except OSError as err:
        raise SpineStudyError(f"cannot read robot description {path}: {err.strerror}") from err
    except tomllib.TOMLDecodeError as err:
        raise SpineStudyError(f"robot description {path} is not valid TOML: {err}") from err
    return parse_robot(raw, str(path))


@functools.cache
def load_robot() -> RobotModel:
    """The packaged ESTER model (cached: it is immutable)."""
    return read_robot(ROBOT_FILE)
