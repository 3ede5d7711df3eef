"""The study design, read from a TOML file (`data/study.toml`).

One file describes a whole study so that stimuli, survey and analysis agree on
it: which strategies and gaits are filmed, how clips are shown, and which
participants are excluded. Every field is documented in docs/study-config.md.
The models are `spinestudy.config` models: unknown keys, wrong types and
non-finite numbers are refused with one line naming the file and the key.
"""

from __future__ import annotations

from pathlib import Path
from string import Formatter
from typing import Annotated, Literal

from pydantic import AfterValidator, AliasChoices, Field, model_validator

from spinestudy.config import Bool, ConfigModel, Float, Int, Str, parse_config
from spinestudy.errors import SpineStudyError
from spinestudy.questionnaires import Blocks, strategy_blocks
from spinestudy.tomlfile import read_toml

DEFAULT_STUDY_FILE = Path("data/study.toml")
REAL_DOG = "time-real"  # the hand-tuned strategy copied from real dogs, H3's by default


class GaitCommand(ConfigModel):
    """The velocity command a gait is filmed at."""

    vx: Float
    wz: Float = 0.0


class RenderSettings(ConfigModel):
    width: Int = Field(960, gt=0)
    height: Int = Field(540, gt=0)
    fps: Int = Field(30, gt=0)
    panel_width: Int = Field(300, ge=0)  # central crop per panel; 0 keeps the full width
    robot_look: Literal["meshes", "boxes"] = "meshes"  # ESTER's visual meshes, or the collision boxes
    supersample: Int = Field(2, ge=1, le=4)  # anti-aliasing of the robot: samples per pixel side; 1 turns it off
    formats: tuple[Literal["webm", "mp4"], ...] = ("mp4",)  # files written per clip; the first is `file`
    min_robot_px: Int = Field(0, ge=0)  # a panel whose robot is ever shorter on screen stops the build
    min_spine_px: Float = Field(0.0, ge=0.0)  # ... or whose spine moves its head and hips less (the baseline exempt)

    @model_validator(mode="after")
    def _distinct_formats(self) -> RenderSettings:
        if not self.formats or len(set(self.formats)) != len(self.formats):
            raise ValueError(
                "render.formats must name each of webm and mp4 at most once, and at least one, "
                f"not {list(self.formats)}"
            )
        return self


class StimuliSettings(ConfigModel):
    """Where the panels come from: this project's simulator, or the researcher's own filmed clips."""

    source: Literal["simulation", "clips"] = "simulation"
    clips: Str = Field("clips", min_length=1)  # source = "clips": the folder of clips, relative to the study file


class Ending(ConfigModel):
    """Where one path out of the study leads: a code to show and, if set, a URL to send the participant to."""

    code: Str = Field(min_length=1)
    url: Str = ""  # e.g. "https://app.prolific.com/submissions/complete?cc={code}"; {code} is replaced

    def target(self) -> str:
        return self.url.replace("{code}", self.code)


class Endings(ConfigModel):
    completed: Ending = Ending(code="SPINE-COMPLETE")
    no_consent: Ending = Ending(code="SPINE-NOCONSENT")
    screened_out: Ending = Ending(code="SPINE-SCREENOUT")  # screen too small, a phone or tablet
    technical_problem: Ending = Ending(code="SPINE-TECHNICAL")
    failed_attention: Ending = Ending(code="SPINE-ATTENTION")


class AttentionChecks(ConfigModel):
    """P.910-style checks among the trials: trap triads from the manifest and/or instructed-response items."""

    count: Int = Field(2, ge=0)
    positions: tuple[Int, ...] = ()  # 0-based places in the whole sequence; empty: spread evenly
    kind: Literal["auto", "trap", "instructed"] = "auto"  # auto: the manifest's trap clips if any, else instructed
    fail_limit: Int = Field(2, ge=1)  # this many failures end the study (failed_attention) and list for rejection

    @model_validator(mode="after")
    def _positions(self) -> AttentionChecks:
        if self.positions and (len(self.positions) != self.count or len(set(self.positions)) != self.count):
            raise ValueError(
                f"positions must list {self.count} distinct places (one per check), got {list(self.positions)}"
            )
        if any(position < 0 for position in self.positions):
            raise ValueError("positions must be 0 or more")
        return self


DESIGN_PLACEHOLDERS = ("videos", "checks", "minutes")  # filled from the study and the measured clips


def _placeholders(text: str) -> str:
    """A participant-facing text may name the design's numbers, and nothing else, in braces."""
    try:
        names = [name for _, name, _, _ in Formatter().parse(text) if name is not None]
    except ValueError as err:
        raise ValueError(f"has a stray brace ({err}); write {{{{ and }}}} for literal braces") from None
    unknown = sorted(set(names) - set(DESIGN_PLACEHOLDERS))
    if unknown:
        known = ", ".join(f"{{{name}}}" for name in DESIGN_PLACEHOLDERS)
        raise ValueError(f"names {', '.join(f'{{{name}}}' for name in unknown)}; the placeholders are {known}")
    return text


DesignText = Annotated[Str, AfterValidator(_placeholders)]


class SurveySettings(ConfigModel):
    consent_text: DesignText = (
        "You will watch {videos} short videos of simulated robots and answer three questions about each. "
        "It takes about {minutes} minutes."
    )
    consent_version: Int = Field(1, ge=1)  # raise it to change consent_text once participants have seen it
    allow_anonymous: Bool = False
    most_least_policy: Literal["block", "warn", "allow"] = "warn"
    endings: Endings = Endings()
    attention: AttentionChecks = AttentionChecks()
    allow_mobile: Bool = False
    allow_tablet: Bool = False
    min_watch_fraction: Float = Field(0.95, gt=0, le=1)  # of a clip's duration, on the server clock, play to ended
    max_playback_failures: Int = Field(3, ge=1)  # player errors before the technical-problem page
    max_stall_s: Float = Field(60.0, gt=0)  # seconds stuck buffering before the technical-problem page
    abandon_after_min: Float = Field(60.0, gt=0)  # an unfinished participant idle this long stops counting in balancing
    bonus_amount: Float = Field(0.0, ge=0)  # per approved participant in the Prolific bonus list; 0: no bonus list
    min_screen_width_px: Int = Field(800, ge=0)
    min_screen_height_px: Int = Field(600, ge=0)
    reason_max_chars: Int = Field(1000, gt=0, le=10_000)
    entry_limit_per_address: Int = Field(20, ge=0)  # new participants per address and window; 0: no limit
    entry_limit_window_min: Float = Field(60.0, gt=0)
    max_events_per_trial: Int = Field(200, ge=10)  # playback events accepted per trial (plays, pauses, ...)
    questionnaires: Blocks = Field(default_factory=dict)  # [survey.questionnaires.NAME]: pages before/after trials


class ExclusionRules(ConfigModel):
    same_most_least_min_trials: Int = Field(3, ge=0)  # the paper's rule; 0 disables it
    require_watched_to_end: Bool = True
    speeder_fraction: Float = Field(0.5, ge=0)  # trials' summed time < fraction x their clips' durations; 0: off
    position_lining_share: Float = Field(0.9, ge=0, le=1)  # 0 disables it
    exclude_duplicate_platform_ids: Bool = True
    failed_attention_checks_min: Int = Field(1, ge=0)  # exclude with at least this many failed checks; 0 disables it


class StudySection(ConfigModel):
    name: Str
    seed: Int
    baseline: Str
    strategies: tuple[Str, ...]
    duration_s: Float = Field(10.0, gt=0)
    variants: Int = Field(3, ge=1)
    # simulation arm (sim/runs/arms.py): "original" puts back its biases; `compat` is the key's older name
    arm: Literal["none", "original"] = Field("none", validation_alias=AliasChoices("arm", "compat"))
    real_dog: Str = Field(REAL_DOG, min_length=1)  # the strategy H3 calls real-dog (`analyse --real-dog` overrides)


class Study(ConfigModel):
    """The whole study file; `study`'s fields are also reachable at the top (`study.seed`)."""

    study: StudySection
    gaits: dict[Str, GaitCommand] = Field(min_length=1)
    render: RenderSettings = RenderSettings()
    stimuli: StimuliSettings = StimuliSettings()
    survey: SurveySettings = SurveySettings()
    exclusion: ExclusionRules = ExclusionRules()

    @model_validator(mode="after")
    def _consistent(self) -> Study:
        top = self.study
        if top.baseline in top.strategies:
            raise ValueError(f"study.baseline {top.baseline!r} must not also be listed in study.strategies")
        if len(set(top.strategies)) != len(top.strategies) or len(top.strategies) < 2:
            raise ValueError("study.strategies must list at least two distinct strategies")
        if len(strategy_blocks(self.survey.questionnaires)) > 1:
            raise ValueError("at most one questionnaire block may be asked per strategy (per_strategy = true)")
        for name, block in self.survey.questionnaires.items():
            if block.gait is not None and block.gait not in self.gaits:
                raise ValueError(f"survey.questionnaires.{name}.gait {block.gait!r} is not one of the study's gaits")
        return self

    def rated_gait(self) -> str | None:
        """The gait of the single-robot clips the per-strategy questionnaire shows; None when none is asked."""
        names = strategy_blocks(self.survey.questionnaires)
        return self.solo_gait(names[0]) if names else None

    def solo_gait(self, block: str) -> str:
        """The gait a block asked per strategy films each robot alone in: its `gait`, else the first."""
        return self.survey.questionnaires[block].gait or next(iter(self.gaits))

    @property
    def name(self) -> str:
        return self.study.name

    @property
    def seed(self) -> int:
        return self.study.seed

    @property
    def baseline(self) -> str:
        return self.study.baseline

    @property
    def strategies(self) -> tuple[str, ...]:
        return self.study.strategies

    @property
    def duration_s(self) -> float:
        return self.study.duration_s

    @property
    def variants(self) -> int:
        return self.study.variants

    def clips_dir(self, study_file: Path) -> Path | None:
        """The folder of the outside clips, relative to the study file's folder; None when the runs are simulated."""
        return Path(study_file).parent / self.stimuli.clips if self.stimuli.source == "clips" else None

    def with_study(self, **changes: object) -> Study:
        """A copy with fields of [study] changed, validated again (for designs and tests)."""
        raw = self.model_dump()
        raw["study"].update(changes)
        return Study.model_validate(raw)


def load_study(path: Path = DEFAULT_STUDY_FILE) -> Study:
    """Read and validate a study file; every problem names the file and the field."""
    if not Path(path).exists():
        raise SpineStudyError(f"study file not found: {path}")
    return parse_study(read_toml(Path(path), "study file"), str(path))


def parse_study(raw: dict[str, object], source: str = "study file") -> Study:
    if "gaits" not in raw or not raw["gaits"]:
        raise SpineStudyError(f"{source}: [gaits] must name at least one gait")
    return parse_config(raw, Study, source)
