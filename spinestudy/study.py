"""The study design, read from a TOML file (`data/study.toml`).

One file describes a whole study so that stimuli, survey and analysis agree on
it: which strategies and gaits are filmed, how clips are shown, and which
participants are excluded. Every field is documented in docs/study-config.md.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from spinestudy.errors import SpineStudyError
from spinestudy.tomlfile import reject_unknown_keys

DEFAULT_STUDY_FILE = Path("data/study.toml")
MOST_LEAST_POLICIES = ("block", "warn", "allow")


@dataclass(frozen=True)
class GaitCommand:
    """The velocity command a gait is filmed at."""

    vx: float
    wz: float = 0.0


@dataclass(frozen=True)
class RenderSettings:
    width: int = 640
    height: int = 480
    fps: int = 30
    panel_width: int = 256  # central crop per panel; 0 keeps the full width


@dataclass(frozen=True)
class SurveySettings:
    consent_text: str = "You will watch short videos of simulated robots and answer three questions about each."
    allow_anonymous: bool = True
    most_least_policy: str = "warn"
    completion_code: str = "SPINE-COMPLETE"
    completion_url: str = ""  # e.g. "https://app.prolific.com/submissions/complete?cc={code}"
    screenout_code: str = "SPINE-SCREENOUT"
    min_screen_width_px: int = 800
    min_screen_height_px: int = 600
    reason_max_chars: int = 1000


@dataclass(frozen=True)
class ExclusionRules:
    same_most_least_min_trials: int = 3  # the paper's rule; 0 disables it
    require_watched_to_end: bool = True
    speeder_fraction: float = 0.5  # total time < fraction x summed clip durations; 0 disables it
    position_lining_share: float = 0.9  # 0 disables it
    exclude_duplicate_platform_ids: bool = True


@dataclass(frozen=True)
class Study:
    name: str
    seed: int
    baseline: str
    strategies: tuple[str, ...]
    gaits: dict[str, GaitCommand]
    duration_s: float = 10.0
    variants: int = 3
    render: RenderSettings = field(default_factory=RenderSettings)
    survey: SurveySettings = field(default_factory=SurveySettings)
    exclusion: ExclusionRules = field(default_factory=ExclusionRules)


def load_study(path: Path = DEFAULT_STUDY_FILE) -> Study:
    """Read and validate a study file; every problem names the file and the field."""
    try:
        raw = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SpineStudyError(f"study file not found: {path}") from None
    except OSError as err:
        raise SpineStudyError(f"cannot read study file {path}: {err.strerror}") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise SpineStudyError(f"{path}: not valid TOML: {err}") from None
    try:
        return parse_study(raw)
    except SpineStudyError as err:
        raise SpineStudyError(f"{path}: {err}") from None


def parse_study(raw: dict[str, Any]) -> Study:
    top = dict(raw.get("study", {}))
    gaits_raw = raw.get("gaits", {})
    if not gaits_raw:
        raise SpineStudyError("[gaits] must name at least one gait")
    gaits = {name: _section(GaitCommand, body, f"gaits.{name}") for name, body in gaits_raw.items()}
    study = Study(
        name=_typed(top, "name", str, "study.name"),
        seed=_typed(top, "seed", int, "study.seed"),
        baseline=_typed(top, "baseline", str, "study.baseline"),
        strategies=tuple(_typed(top, "strategies", list, "study.strategies")),
        gaits=gaits,
        duration_s=float(top.get("duration_s", 10.0)),
        variants=int(top.get("variants", 3)),
        render=_section(RenderSettings, raw.get("render", {}), "render"),
        survey=_section(SurveySettings, raw.get("survey", {}), "survey"),
        exclusion=_section(ExclusionRules, raw.get("exclusion", {}), "exclusion"),
    )
    _validate(study)
    return study


def _typed(table: dict[str, Any], key: str, kind: type, where: str) -> Any:
    if key not in table:
        raise SpineStudyError(f"{where} is missing")
    value = table[key]
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        raise SpineStudyError(f"{where} must be of type {kind.__name__}, not {value!r}")
    return value


def _section(cls: type, body: dict[str, Any], where: str) -> Any:
    """Build a dataclass from a TOML table, refusing unknown keys and wrong types."""
    known = {f.name: f for f in fields(cls)}
    reject_unknown_keys(body, known, f"[{where}]")
    values: dict[str, Any] = {}
    for key, value in body.items():
        expected = known[key].type
        if isinstance(value, bool) != ("bool" in str(expected)):
            raise SpineStudyError(f"{where}.{key} has the wrong type: {value!r}")
        if isinstance(value, int | float) and not isinstance(value, bool) and not math.isfinite(value):
            raise SpineStudyError(f"{where}.{key} must be finite, not {value!r}")
        values[key] = float(value) if "float" in str(expected) and isinstance(value, int) else value
    return cls(**values)


def _validate(study: Study) -> None:
    if study.baseline in study.strategies:
        raise SpineStudyError(f"study.baseline {study.baseline!r} must not also be listed in study.strategies")
    if len(set(study.strategies)) != len(study.strategies) or len(study.strategies) < 2:
        raise SpineStudyError("study.strategies must list at least two distinct strategies")
    if not math.isfinite(study.duration_s) or study.duration_s <= 0:
        raise SpineStudyError(f"study.duration_s must be a positive number of seconds, not {study.duration_s}")
    if study.variants < 1:
        raise SpineStudyError(f"study.variants must be at least 1, not {study.variants}")
    if study.survey.most_least_policy not in MOST_LEAST_POLICIES:
        raise SpineStudyError(
            f"survey.most_least_policy must be one of {', '.join(MOST_LEAST_POLICIES)}, "
            f"not {study.survey.most_least_policy!r}"
        )
    for name, command in study.gaits.items():
        if not all(math.isfinite(v) for v in (command.vx, command.wz)):
            raise SpineStudyError(f"gaits.{name}: vx and wz must be finite numbers")
    share = study.exclusion.position_lining_share
    if not 0 <= share <= 1:
        raise SpineStudyError(f"exclusion.position_lining_share must lie in [0, 1], not {share}")
