"""Spine strategies: what the four spine joints aim for, and how stiffly, at each control step.

A strategy maps (gait phase, robot state, feet in the base frame) to a target angle,
a stiffness Kp and a damping Kd per spine joint; the locomotion controller applies
τ = Kp·(θ_d − θ) − Kd·θ̇ + τ_ff. The numbers live in `sim/config/strategies.toml`,
one table per strategy, gait and joint, so a study can change them without code.
Adding a strategy is one class here plus one entry in `STRATEGIES`.
Formulas, sources and where the paper and the original code disagree: docs/strategies.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Generic, NamedTuple, Protocol, TypeVar

import numpy as np

from sim.control.model import Leg
from sim.control.state import RobotState
from sim.defaults import STRATEGY_NAMES
from spinestudy.config import ConfigModel, Float, NonNegative, parse_config
from spinestudy.errors import SpineStudyError
from spinestudy.tomlfile import read_toml

STRATEGY_FILE = Path(__file__).parents[1] / "config" / "strategies.toml"

# TOML table names of the spine joints, in sim.control.model.SPINE_JOINTS order (FP, FY, RP, RY)
JOINT_KEYS = ("front_pitch", "front_yaw", "rear_pitch", "rear_yaw")


class SpineCommand(NamedTuple):
    """Per spine joint, SPINE_JOINTS order: target angle (rad), Kp (Nm/rad), Kd (Nm·s/rad)."""

    target: np.ndarray
    kp: np.ndarray
    kd: np.ndarray


class Strategy(Protocol):
    name: str
    locks_spine: bool

    def command(
        self, phase: float, state: RobotState, feet_body: np.ndarray, neutral_feet_body: np.ndarray
    ) -> SpineCommand:
        """Spine command at FL phase `phase` in [0, 1); feet (4, 3) in the base frame, LEGS order."""
        ...


class StiffnessJoint(ConfigModel):
    kp_amplitude: Float  # Nm/rad
    kp_phase_deg: Float
    kp_offset: Float  # Nm/rad
    kd: NonNegative  # Nm·s/rad


class FootJoint(ConfigModel):
    gain: Float  # pitch: rad per m of fore-aft foot offset; yaw: rad per rad of foot-line angle
    kp: NonNegative  # Nm/rad
    kd: NonNegative  # Nm·s/rad


class TimeJoint(ConfigModel):
    amplitude_deg: Float
    phase_deg: Float
    kp: NonNegative  # Nm/rad
    kd: NonNegative  # Nm·s/rad


J = TypeVar("J", StiffnessJoint, FootJoint, TimeJoint)


class SpineJoints(ConfigModel, Generic[J]):
    """One strategy's table for one gait: a parameter set per spine joint (JOINT_KEYS)."""

    front_pitch: J
    front_yaw: J
    rear_pitch: J
    rear_yaw: J

    def in_order(self) -> tuple[J, J, J, J]:
        """SPINE_JOINTS order."""
        return (self.front_pitch, self.front_yaw, self.rear_pitch, self.rear_yaw)


class NoParameters(ConfigModel):
    """The table of a strategy that takes no parameters (fixed): empty."""


JointParams = type[StiffnessJoint] | type[FootJoint] | type[TimeJoint]
# one model per joint parameter set: pydantic builds a generic's parametrisation once
_TABLES: dict[JointParams, type[SpineJoints[Any]]] = {
    StiffnessJoint: SpineJoints[StiffnessJoint],
    FootJoint: SpineJoints[FootJoint],
    TimeJoint: SpineJoints[TimeJoint],
}


@dataclass(frozen=True)
class StrategyOptions:
    """How a strategy reads its signals where the original code differs from the paper (sim.runs.arms)."""

    foot_pitch_from_max_x: bool = False  # foot tracking: the largest fore-aft foot position, not the mean offset


DEFAULT_OPTIONS = StrategyOptions()


class StrategyClass(Protocol):
    """A strategy class: its joint parameter model (None: no parameters) and its constructor."""

    Joint: JointParams | None

    def __call__(self, name: str, joints: tuple[Any, ...], options: StrategyOptions = DEFAULT_OPTIONS) -> Strategy: ...


class FixedSpine:
    """The baseline: the world locks the spine at 0, so it takes no torque and no power."""

    Joint: ClassVar[JointParams | None] = None
    locks_spine = True

    def __init__(self, name: str, joints: tuple[Any, ...], options: StrategyOptions = DEFAULT_OPTIONS) -> None:
        self.name = name

    def command(
        self, phase: float, state: RobotState, feet_body: np.ndarray, neutral_feet_body: np.ndarray
    ) -> SpineCommand:
        return SpineCommand(np.zeros(4), np.zeros(4), np.zeros(4))


class StiffnessSpine:
    """A straight spine whose stiffness rises and falls once per gait cycle: Kp = |A·sin(2πφ + B) + C|."""

    Joint: ClassVar[JointParams | None] = StiffnessJoint
    locks_spine = False

    def __init__(
        self, name: str, joints: tuple[StiffnessJoint, ...], options: StrategyOptions = DEFAULT_OPTIONS
    ) -> None:
        self.name = name
        self._amplitude = np.array([j.kp_amplitude for j in joints])
        self._phase = np.radians([j.kp_phase_deg for j in joints])
        self._offset = np.array([j.kp_offset for j in joints])
        self._kd = np.array([j.kd for j in joints])

    def command(
        self, phase: float, state: RobotState, feet_body: np.ndarray, neutral_feet_body: np.ndarray
    ) -> SpineCommand:
        # abs as in the original: a negative stiffness would push the spine away from straight
        kp = np.abs(self._amplitude * np.sin(2.0 * math.pi * phase + self._phase) + self._offset)
        return SpineCommand(np.zeros(4), kp, self._kd.copy())


def foot_line_angle(left: np.ndarray, right: np.ndarray) -> float:
    """Signed angle (rad, about +z) that turns the +y axis onto the right-to-left foot vector.

    0 when the feet are side by side; negative when the left foot leads (is further
    forward). The paper's acos is unsigned and so could only ever bend the spine one way.
    """
    d = np.asarray(left, dtype=float) - np.asarray(right, dtype=float)
    return math.atan2(-d[0], d[1])


class FootTrackingSpine:
    """The spine follows the feet: pitch with their fore-aft reach, yaw with the line between them.

    With `foot_pitch_from_max_x` (the original arm) the pitch signal is the original code's: the larger
    absolute fore-aft position of that end's feet, not their mean offset from neutral (docs/strategies.md).
    """

    Joint: ClassVar[JointParams | None] = FootJoint
    locks_spine = False

    def __init__(self, name: str, joints: tuple[FootJoint, ...], options: StrategyOptions = DEFAULT_OPTIONS) -> None:
        self.name = name
        self._pitch_from_max_x = options.foot_pitch_from_max_x
        self._gain = np.array([j.gain for j in joints])
        self._kp = np.array([j.kp for j in joints])
        self._kd = np.array([j.kd for j in joints])

    def command(
        self, phase: float, state: RobotState, feet_body: np.ndarray, neutral_feet_body: np.ndarray
    ) -> SpineCommand:
        if self._pitch_from_max_x:
            x = feet_body[:, 0]
            front_pitch, rear_pitch = max(x[Leg.FL], x[Leg.FR]), max(x[Leg.RL], x[Leg.RR])
        else:
            offset_x = feet_body[:, 0] - neutral_feet_body[:, 0]
            front_pitch = 0.5 * (offset_x[Leg.FL] + offset_x[Leg.FR])
            rear_pitch = 0.5 * (offset_x[Leg.RL] + offset_x[Leg.RR])
        signal = np.array(
            [
                front_pitch,
                foot_line_angle(feet_body[Leg.FL, :2], feet_body[Leg.FR, :2]),
                rear_pitch,
                foot_line_angle(feet_body[Leg.RL, :2], feet_body[Leg.RR, :2]),
            ]
        )
        return SpineCommand(self._gain * signal, self._kp.copy(), self._kd.copy())


class TimeVaryingSpine:
    """A spine wave locked to the gait clock: pitch twice per cycle, yaw once (as in the original)."""

    Joint: ClassVar[JointParams | None] = TimeJoint
    locks_spine = False
    CYCLES_PER_GAIT_CYCLE = np.array([2.0, 1.0, 2.0, 1.0])  # FP, FY, RP, RY

    def __init__(self, name: str, joints: tuple[TimeJoint, ...], options: StrategyOptions = DEFAULT_OPTIONS) -> None:
        self.name = name
        self._amplitude = np.radians([j.amplitude_deg for j in joints])
        self._phase = np.radians([j.phase_deg for j in joints])
        self._kp = np.array([j.kp for j in joints])
        self._kd = np.array([j.kd for j in joints])

    def command(
        self, phase: float, state: RobotState, feet_body: np.ndarray, neutral_feet_body: np.ndarray
    ) -> SpineCommand:
        angle = 2.0 * math.pi * self.CYCLES_PER_GAIT_CYCLE * phase + self._phase
        return SpineCommand(self._amplitude * np.sin(angle), self._kp.copy(), self._kd.copy())


# strategy name (the TOML section) -> class; time-real and time-opt differ only in their numbers
STRATEGIES: dict[str, StrategyClass] = dict(
    zip(
        STRATEGY_NAMES, (FixedSpine, StiffnessSpine, FootTrackingSpine, TimeVaryingSpine, TimeVaryingSpine), strict=True
    )
)


def _check_name(name: str) -> StrategyClass:
    if name not in STRATEGIES:
        raise SpineStudyError(f"unknown strategy {name!r}; valid strategies: {', '.join(STRATEGY_NAMES)}")
    return STRATEGIES[name]


def parse_gait_params(name: str, gait_table: Any, where: str = "") -> tuple[Any, ...]:
    """Validate one strategy's table for one gait; returns one parameter set per spine joint."""
    cls = _check_name(name).Joint
    where = where or name
    if cls is None:
        parse_config(gait_table, NoParameters, where)
        return ()
    return parse_config(gait_table, _TABLES[cls], where).in_order()


def read_strategy_file(path: Path | None = None) -> dict[str, dict[str, dict[str, Any]]]:
    """The whole strategy file, every table validated: strategy -> gait -> raw joint tables."""
    path = Path(path) if path is not None else STRATEGY_FILE
    raw = read_toml(path, "strategy file")
    for name, gaits in raw.items():
        _check_name(name)
        if not isinstance(gaits, dict) or not gaits:
            raise SpineStudyError(f"{path}: [{name}] must hold one table per gait")
        for gait, table in gaits.items():
            parse_gait_params(name, table, f"{path}: {name}.{gait}")
    return raw


def strategy_params(name: str, gait: str, params_file: Path | None = None) -> dict[str, Any]:
    """The raw parameter tables of one strategy and gait: what a run records and hashes."""
    _check_name(name)
    raw = read_strategy_file(params_file)
    gaits = raw.get(name)
    if gaits is None:
        raise SpineStudyError(f"strategy file {params_file or STRATEGY_FILE} has no [{name}] section")
    if gait not in gaits:
        raise SpineStudyError(f"strategy {name!r} has no parameters for gait {gait!r}; valid gaits: {', '.join(gaits)}")
    return gaits[gait]


def build_strategy(name: str, gait_table: Mapping[str, Any], options: StrategyOptions = DEFAULT_OPTIONS) -> Strategy:
    """A strategy from its raw parameter tables (e.g. the ones stored in a RunConfig), with its options."""
    joints = parse_gait_params(name, dict(gait_table))
    return STRATEGIES[name](name, joints, options)


def load_strategy(
    name: str, gait: str, params_file: Path | None = None, options: StrategyOptions = DEFAULT_OPTIONS
) -> Strategy:
    """The named strategy with its parameters for `gait` from the strategy file, with its options."""
    return build_strategy(name, strategy_params(name, gait, params_file), options)
