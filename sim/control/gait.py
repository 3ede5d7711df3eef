"""Gaits and the phase clock (CPG): which leg is in stance when.

A gait is data (sim/config/gaits.toml). The clock is a sawtooth phase phi in
[0, 1) per gait cycle; leg i has its own phase (phi + psi_i) mod 1, where 0 is
its touchdown and it is in stance while that phase is below the duty factor.
The front-left phase is the reference the spine strategies follow.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, NamedTuple, TypeVar

import numpy as np
from pydantic import Field, model_validator

from sim.control.jit import kernel
from spinestudy.config import ConfigModel, Float, Positive, Str, parse_config
from spinestudy.errors import SpineStudyError
from spinestudy.tomlfile import read_toml, read_validated

LEGS = ("fl", "fr", "rl", "rr")
GAITS_FILE = Path(__file__).parents[1] / "config" / "gaits.toml"
_PRESET_KEYS = {"preset", "presets"}
_T = TypeVar("_T")
_NOT_RUN_PARAMS = ("command",)  # a run records its own command as cmd_vx, cmd_wz

Offset = Annotated[Float, Field(ge=0.0, lt=1.0)]  # a share of the cycle
Ratio = Annotated[Float, Field(gt=0.0, lt=1.0)]


class LegOffsets(ConfigModel):
    """Phase offset psi of each leg (a share of the cycle): its own phase is (phi + psi) mod 1."""

    fl: Offset
    fr: Offset
    rl: Offset
    rr: Offset


class VelocityCommand(ConfigModel):
    vx: Float  # m/s forward
    wz: Float  # rad/s yaw rate


class Timing(ConfigModel):
    """A named timing preset: it may override these keys of its gait only."""

    stance_s: Positive | None = None
    swing_s: Positive | None = None
    swing_ratio: Ratio | None = None
    max_stride_m: Positive | None = None


class GaitTable(ConfigModel):
    """One gait at one timing: the table a run records and hashes (its presets merged in)."""

    stance_s: Positive
    swing_s: Positive | None = None
    swing_ratio: Ratio | None = None  # if set, swing = stance * r / (1 - r) at every speed
    offsets: LegOffsets
    command: VelocityCommand = VelocityCommand(vx=0.0, wz=0.0)
    max_stride_m: Positive | None = None

    @model_validator(mode="after")
    def _one_swing(self) -> GaitTable:
        if (self.swing_s is None) == (self.swing_ratio is None):
            raise ValueError("give exactly one of swing_s and swing_ratio")
        return self


class GaitEntry(ConfigModel):
    """A gait's table in gaits.toml: a GaitTable whose timing may come from named presets."""

    stance_s: Positive | None = None
    swing_s: Positive | None = None
    swing_ratio: Ratio | None = None
    offsets: LegOffsets
    command: VelocityCommand = VelocityCommand(vx=0.0, wz=0.0)
    max_stride_m: Positive | None = None
    preset: Str | None = None
    presets: dict[Str, Timing] = Field(default_factory=dict)


class GaitTiming(NamedTuple):
    """A gait's timing at one forward speed."""

    stance_s: float
    swing_s: float
    cycle_s: float
    duty: float  # stance share of the cycle


@dataclass(frozen=True)
class GaitSpec:
    name: str
    stance_s: float
    swing_s: float
    offsets: tuple[float, float, float, float]  # LEGS order
    max_stride_m: float | None = None
    command: tuple[float, float] = (0.0, 0.0)  # (vx m/s, wz rad/s) when a run is given none
    swing_ratio: float | None = None  # if set, swing = stance * r / (1 - r) at every speed (swing_s at rest)
    # timing_at's answers by speed: the controller asks several times per step, and a run holds one speed
    _timings: dict[float, GaitTiming] = field(default_factory=dict, init=False, repr=False, compare=False)

    def timing_at(self, vx: float) -> GaitTiming:
        """Stance, swing, cycle and duty at forward speed vx.

        Stance is the table value, capped so a stance covers <= max_stride_m; swing is fixed, or (the
        original code's rule) a fixed share of the cycle.
        """
        timing = self._timings.get(vx)
        if timing is None:
            stance = self.stance_s
            if self.max_stride_m is not None and abs(vx) >= 1e-9:
                stance = min(self.stance_s, self.max_stride_m / abs(vx))
            swing = self.swing_s if self.swing_ratio is None else stance * self.swing_ratio / (1.0 - self.swing_ratio)
            timing = self._timings[vx] = GaitTiming(stance, swing, stance + swing, stance / (stance + swing))
        return timing

    def stance_at(self, vx: float) -> float:
        return self.timing_at(vx).stance_s

    def swing_at(self, vx: float) -> float:
        return self.timing_at(vx).swing_s

    def cycle_at(self, vx: float) -> float:
        return self.timing_at(vx).cycle_s

    def duty_at(self, vx: float) -> float:
        return self.timing_at(vx).duty

    def touchdown_order(self) -> tuple[str, ...]:
        """Legs in the order they touch down within one FL-referenced cycle (FL first)."""
        touchdown_phi = [(1.0 - psi) % 1.0 for psi in self.offsets]
        return tuple(leg for _, leg in sorted(zip(touchdown_phi, LEGS, strict=True)))


def load_gaits(path: Path = GAITS_FILE) -> dict[str, GaitSpec]:
    """Read and validate every gait of a gaits file (each at its default timing preset)."""
    return parse_gaits(read_toml(path, "gaits file"), str(path))


def parse_gaits(raw: dict[str, Any], source: str) -> dict[str, GaitSpec]:
    """Every gait at its default timing; every other preset is validated too."""
    if not raw:
        raise SpineStudyError(f"{source}: defines no gait")
    for name, body in raw.items():
        for preset in parse_config(body, GaitEntry, f"{source}: gait {name!r}").presets:
            parse_gait(name, resolve_preset(name, body, preset, source), f"{source} (preset {preset!r})")
    return {name: parse_gait(name, resolve_preset(name, body, None, source), source) for name, body in raw.items()}


def load_gait(name: str, path: Path = GAITS_FILE) -> GaitSpec:
    return _pick(load_gaits(path), name)


def gait_presets(name: str, path: Path = GAITS_FILE) -> tuple[str, ...]:
    """The timing presets a gait offers (its default first); empty if it has one timing only."""
    raw = read_toml(path, "gaits file")
    entry = parse_config(_pick(raw, name), GaitEntry, f"{path}: gait {name!r}")
    return tuple(sorted(entry.presets, key=lambda p: (p != entry.preset, p)))


def gait_table(name: str, preset: str | None = None, path: Path = GAITS_FILE) -> dict[str, Any]:
    """The raw TOML table of one gait at a timing preset (None: the gait's default), validated:
    what a run records and hashes.

    The default command is left out: it is not what a run uses (that is recorded
    as cmd_vx, cmd_wz), and leaving it out keeps the digests of cached runs.
    """
    raw = read_validated(path, "gaits file", parse_gaits)
    table = resolve_preset(name, _pick(raw, name), preset, str(path))
    return {key: value for key, value in table.items() if key not in _NOT_RUN_PARAMS}


def resolve_preset(name: str, body: Any, preset: str | None, source: str) -> Any:
    """A gait's raw table with its timing preset (`preset`, or the table's own default) merged in.

    A gait may offer named timings, e.g. the trot's `paper-table` and `original-code`:
    `[trot.presets.NAME]` tables override timing keys of `[trot]`, whose `preset` names the default.
    """
    if not isinstance(body, dict) or not (_PRESET_KEYS & set(body) or preset):
        return body
    where = f"{source}: gait {name!r}"
    entry = parse_config(body, GaitEntry, where)
    chosen = preset or entry.preset
    if chosen not in entry.presets:
        offered = ", ".join(sorted(entry.presets)) or "none"
        raise SpineStudyError(f"{where}: unknown timing preset {chosen!r}; presets: {offered}")
    base = {key: value for key, value in body.items() if key not in _PRESET_KEYS}
    return {**base, **body["presets"][chosen]}


def _pick(gaits: dict[str, _T], name: str) -> _T:
    if name not in gaits:
        raise SpineStudyError(f"unknown gait {name!r}; valid gaits: {', '.join(sorted(gaits))}")
    return gaits[name]


def parse_gait(name: str, body: Any, source: str) -> GaitSpec:
    """A validated gait from its raw table (one timing); errors name the source, the gait and the key."""
    table = parse_config(body, GaitTable, f"{source}: gait {name!r}")
    ratio = table.swing_ratio
    swing = table.swing_s if ratio is None else table.stance_s * ratio / (1.0 - ratio)
    assert swing is not None  # GaitTable holds exactly one of swing_s and swing_ratio
    offsets = table.offsets
    return GaitSpec(
        name,
        table.stance_s,
        swing,
        (offsets.fl, offsets.fr, offsets.rl, offsets.rr),
        table.max_stride_m,
        (table.command.vx, table.command.wz),
        ratio,
    )


def leg_phases(phi: float, gait: GaitSpec) -> np.ndarray:
    """Each leg's own phase in [0, 1), LEGS order; 0 is that leg's touchdown."""
    return np.mod(phi + np.asarray(gait.offsets), 1.0)


def planned_stance(phi: float, gait: GaitSpec, vx: float) -> np.ndarray:
    """(4,) bool: legs the gait puts in stance at reference phase phi."""
    return leg_phases(phi, gait) < gait.duty_at(vx)


@kernel
def contact_schedule_kernel(
    phi: float, offsets: tuple[float, float, float, float], cycle: float, duty: float, steps: int, dt: float
) -> np.ndarray:
    """(steps, 4) bool planned stance over an MPC horizon, for the timing's cycle and duty.

    Step 0 is the stance now (its force is applied now); step k >= 1 is the
    stance at the middle of its interval, [k dt, (k + 1) dt] from now.
    """
    schedule = np.empty((steps, 4), dtype=np.bool_)
    for k in range(steps):
        ahead = 0.0 if k == 0 else (k + 0.5) * dt
        for leg in range(4):
            schedule[k, leg] = (phi + ahead / cycle + offsets[leg]) % 1.0 < duty
    return schedule


class PhaseClock:
    """The sawtooth phase phi, advanced by dt / t_cycle so the cycle may change with speed."""

    def __init__(self, gait: GaitSpec, phi0: float = 0.0) -> None:
        self.gait = gait
        self.phi = phi0 % 1.0

    def advance(self, dt: float, vx: float) -> float:
        self.phi = (self.phi + dt / self.gait.cycle_at(vx)) % 1.0
        return self.phi
