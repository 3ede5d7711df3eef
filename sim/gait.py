"""Gaits and the phase clock (CPG): which leg is in stance when.

A gait is data (sim/config/gaits.toml). The clock is a sawtooth phase phi in
[0, 1) per gait cycle; leg i has its own phase (phi + psi_i) mod 1, where 0 is
its touchdown and it is in stance while that phase is below the duty factor.
The front-left phase is the reference the spine strategies follow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from sim.jit import kernel
from spinestudy.errors import SpineStudyError
from spinestudy.tomlfile import read_toml, read_validated, reject_unknown_keys

LEGS = ("fl", "fr", "rl", "rr")
GAITS_FILE = Path(__file__).with_name("config") / "gaits.toml"
_KEYS = {"stance_s", "swing_s", "swing_ratio", "offsets", "command", "max_stride_m"}
_PRESET_KEYS = {"preset", "presets"}
_T = TypeVar("_T")
_NOT_RUN_PARAMS = ("command",)  # a run records its own command as cmd_vx, cmd_wz


@dataclass(frozen=True)
class GaitSpec:
    name: str
    stance_s: float
    swing_s: float
    offsets: tuple[float, float, float, float]  # LEGS order
    max_stride_m: float | None = None
    command: tuple[float, float] = (0.0, 0.0)  # (vx m/s, wz rad/s) when a run is given none
    swing_ratio: float | None = None  # if set, swing = stance * r / (1 - r) at every speed (swing_s at rest)

    def stance_at(self, vx: float) -> float:
        """Stance time at forward speed vx: the table value, capped so a stance covers <= max_stride_m."""
        if self.max_stride_m is None or abs(vx) < 1e-9:
            return self.stance_s
        return min(self.stance_s, self.max_stride_m / abs(vx))

    def swing_at(self, vx: float) -> float:
        """Swing time at vx: fixed, or (the original code's rule) a fixed share of the cycle."""
        if self.swing_ratio is None:
            return self.swing_s
        return self.stance_at(vx) * self.swing_ratio / (1.0 - self.swing_ratio)

    def cycle_at(self, vx: float) -> float:
        return self.stance_at(vx) + self.swing_at(vx)

    def duty_at(self, vx: float) -> float:
        return self.stance_at(vx) / self.cycle_at(vx)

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
        for preset in body.get("presets", {}) if isinstance(body, dict) and isinstance(body.get("presets"), dict) else ():
            parse_gait(name, resolve_preset(name, body, preset, source), f"{source} (preset {preset!r})")
    return {name: parse_gait(name, resolve_preset(name, body, None, source), source) for name, body in raw.items()}


def load_gait(name: str, path: Path = GAITS_FILE) -> GaitSpec:
    return _pick(load_gaits(path), name)


def gait_presets(name: str, path: Path = GAITS_FILE) -> tuple[str, ...]:
    """The timing presets a gait offers (its default first); empty if it has one timing only."""
    body = _pick(read_toml(path, "gaits file"), name)
    presets = body.get("presets", {}) if isinstance(body, dict) else {}
    default = body.get("preset")
    return tuple(sorted(presets, key=lambda p: (p != default, p))) if isinstance(presets, dict) else ()


def gait_table(name: str, preset: str | None = None, path: Path = GAITS_FILE) -> dict[str, Any]:
    """The raw TOML table of one gait at a timing preset (None: the gait's default), validated:
    what a run records and hashes.

    The default command is left out: it is not what a run uses (that is recorded
    as cmd_vx, cmd_wz), and leaving it out keeps the digests of cached runs.
    """
    raw = read_validated(path, "gaits file", parse_gaits)
    table = resolve_preset(name, _pick(raw, name), preset, str(path))
    parse_gait(name, table, str(path))
    return {key: value for key, value in table.items() if key not in _NOT_RUN_PARAMS}


def resolve_preset(name: str, body: Any, preset: str | None, source: str) -> Any:
    """A gait table with its timing preset (`preset`, or the table's own default) merged in.

    A gait may offer named timings, e.g. the trot's `paper-table` and `original-code`:
    `[trot.presets.NAME]` tables override keys of `[trot]`, whose `preset` names the default.
    """
    if not isinstance(body, dict) or not (_PRESET_KEYS & set(body) or preset):
        return body
    where = f"{source}: gait {name!r}"
    presets = body.get("presets", {})
    if not isinstance(presets, dict) or not all(isinstance(p, dict) for p in presets.values()):
        raise SpineStudyError(f"{where}: presets must be tables, e.g. [{name}.presets.NAME]")
    chosen = preset or body.get("preset")
    if chosen not in presets:
        offered = ", ".join(sorted(presets)) or "none"
        raise SpineStudyError(f"{where}: unknown timing preset {chosen!r}; presets: {offered}")
    timing = ("stance_s", "swing_s", "swing_ratio", "max_stride_m")
    for key in presets[chosen]:
        if key not in timing:
            raise SpineStudyError(f"{where}: preset {chosen!r} may set only {', '.join(timing)}, not {key!r}")
    base = {key: value for key, value in body.items() if key not in _PRESET_KEYS}
    return {**base, **presets[chosen]}


def _pick(gaits: dict[str, _T], name: str) -> _T:
    if name not in gaits:
        raise SpineStudyError(f"unknown gait {name!r}; valid gaits: {', '.join(sorted(gaits))}")
    return gaits[name]


def parse_gait(name: str, body: Any, source: str) -> GaitSpec:
    """A validated gait from its raw table; errors name the source, the gait and the key."""
    where = f"{source}: gait {name!r}"
    if not isinstance(body, dict):
        raise SpineStudyError(f"{where} must be a table")
    reject_unknown_keys(body, _KEYS, where)
    stance = _positive(body, "stance_s", where)
    if ("swing_s" in body) == ("swing_ratio" in body):
        raise SpineStudyError(f"{where}: give exactly one of swing_s and swing_ratio")
    ratio = _positive(body, "swing_ratio", where) if "swing_ratio" in body else None
    if ratio is not None and ratio >= 1.0:
        raise SpineStudyError(f"{where}.swing_ratio must be below 1, not {ratio}")
    swing = _positive(body, "swing_s", where) if ratio is None else stance * ratio / (1.0 - ratio)
    offsets_raw = body.get("offsets")
    if not isinstance(offsets_raw, dict) or set(offsets_raw) != set(LEGS):
        raise SpineStudyError(f"{where}: offsets must give exactly {', '.join(LEGS)}")
    offsets = tuple(_number(offsets_raw, leg, f"{where}: offsets") for leg in LEGS)
    if any(not 0.0 <= psi < 1.0 for psi in offsets):
        raise SpineStudyError(f"{where}: offsets must lie in [0, 1)")
    stride = _positive(body, "max_stride_m", where) if "max_stride_m" in body else None
    command = body.get("command", {"vx": 0.0, "wz": 0.0})
    if not isinstance(command, dict) or set(command) != {"vx", "wz"}:
        raise SpineStudyError(f"{where}: command must give exactly vx, wz")
    vx, wz = (_number(command, key, f"{where}: command") for key in ("vx", "wz"))
    return GaitSpec(name, stance, swing, offsets, stride, (vx, wz), ratio)  # type: ignore[arg-type]


def _number(table: dict[str, Any], key: str, where: str) -> float:
    value = table.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SpineStudyError(f"{where}.{key} must be a finite number, not {value!r}")
    return float(value)


def _positive(table: dict[str, Any], key: str, where: str) -> float:
    value = _number(table, key, where)
    if value <= 0.0:
        raise SpineStudyError(f"{where}.{key} must be positive, not {value}")
    return value


def leg_phases(phi: float, gait: GaitSpec) -> np.ndarray:
    """Each leg's own phase in [0, 1), LEGS order; 0 is that leg's touchdown."""
    return np.mod(phi + np.asarray(gait.offsets), 1.0)


def planned_stance(phi: float, gait: GaitSpec, vx: float) -> np.ndarray:
    """(4,) bool: legs the gait puts in stance at reference phase phi."""
    return leg_phases(phi, gait) < gait.duty_at(vx)


def contact_schedule(phi: float, gait: GaitSpec, vx: float, steps: int, dt: float) -> np.ndarray:
    """(steps, 4) bool planned stance over an MPC horizon.

    Step 0 is the stance now (its force is applied now); step k >= 1 is the
    stance at the middle of its interval, [k dt, (k + 1) dt] from now.
    """
    return _contact_schedule(phi, gait.offsets, gait.cycle_at(vx), gait.duty_at(vx), steps, dt)


@kernel
def _contact_schedule(
    phi: float, offsets: tuple[float, float, float, float], cycle: float, duty: float, steps: int, dt: float
) -> np.ndarray:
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
