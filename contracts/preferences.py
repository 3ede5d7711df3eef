"""Simulated participants' preferences and their choice model (docs/analysis.md).

The survey's simulator (survey_app/simulate.py) drives the running survey with
these choices; the analysis simulates whole studies with them (the power study,
the tests, the benchmark). A study whose true utilities are known lets the
analysis prove it recovers them.

The choice model is a random-utility model with Gumbel noise. A panel showing
strategy s at position k is perceived as

    v = u[gait][s] + position_bias[k] + noise * G,   G ~ Gumbel(0, 1),

and the three panels are ranked by v: most natural is the top, least natural
the bottom. Sorting Gumbel-perturbed utilities draws a Plackett-Luce ranking
with log-worths (u + bias) / noise (Luce's choice axiom), so a Plackett-Luce
fit of the answers estimates `Preferences.pl_utility`, the utilities on the
scale the analysis reports.

Careless responders ignore the videos and click one panel for all three
questions: a *liner* always the same panel, anyone else a random panel per
trial. Both answer most == least on every trial, so the paper's rule catches
them; liners also trip the position-lining rule.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import Field, field_validator

from contracts.manifest import Clip
from spinestudy.config import ConfigModel, Float, Str, parse_config
from spinestudy.constants import PANELS
from spinestudy.errors import SpineStudyError
from spinestudy.questionnaires import Block
from spinestudy.tomlfile import read_toml

ALL_GAITS = "*"  # key of the utilities that apply to every gait unless overridden
PAGE_LOAD_S = 1.5  # from a trial page load to the first play
REASONS = (
    "the {s} one moves most like a real animal",
    "the {s} one looks smooth and relaxed",
    "the {s} one's back moves the way a dog's does",
)

Share = Annotated[Float, Field(ge=0, le=1)]
NonNegative = Annotated[Float, Field(ge=0)]


class ParticipantTraits(ConfigModel):
    """The `[participants]` table: how simulated participants watch and answer."""

    noise: Annotated[Float, Field(gt=0)] = 1.0  # Gumbel scale, in utility units
    position_bias: tuple[Float, Float, Float] = (0.0, 0.0, 0.0)  # L, M, R, in utility units
    careless_share: Share = 0.0
    careless_lining_share: Share = 0.5  # of the careless, the share who always click one panel
    interact_agreement: Share = 0.977  # P(would-interact == most natural) for attentive participants
    reason_share: Share = 0.2  # P(an attentive participant writes a reason)
    latency_mean_s: NonNegative = 3.0  # attentive answer latency after the clip ends (exponential)
    replay_mean: NonNegative = 0.3  # attentive replays per trial (Poisson)
    rating_slope: NonNegative = 1.0  # scale points a sub-scale item (Godspeed's) leans per unit of utility


class Preferences(ParticipantTraits):
    """What simulated participants like: `utilities[gait][strategy]`; the gait `"*"` holds every gait's defaults."""

    utilities: dict[Str, dict[Str, Float]]

    def utility(self, gait: str, strategy: str) -> float:
        for key in (gait, ALL_GAITS):
            table = self.utilities.get(key, {})
            if strategy in table:
                return float(table[strategy])
        raise SpineStudyError(f"preferences give no utility for strategy {strategy!r} in gait {gait!r}")

    def pl_utility(self, gait: str, strategy: str, baseline: str) -> float:
        """The true utility on the Plackett-Luce scale the analysis fits: baseline 0, noise 1."""
        return (self.utility(gait, strategy) - self.utility(gait, baseline)) / self.noise

    def check_covers(self, gaits: Sequence[str], strategies: Sequence[str]) -> None:
        """Refuse a study whose strategies the preferences do not price."""
        for gait in gaits:
            for strategy in strategies:
                self.utility(gait, strategy)


class PreferencesFile(ConfigModel):
    """A preferences TOML: `[participants]`, and `[utilities]` with strategy = number defaults
    and `[utilities.<gait>]` overrides."""

    participants: ParticipantTraits = ParticipantTraits()
    utilities: Annotated[dict[Str, Float | dict[Str, Float]], Field(min_length=1)]

    @field_validator("utilities", mode="before")
    @classmethod
    def _numbers_or_gait_tables(cls, value: object) -> object:
        """Name a wrong leaf by its key, rather than by both members of the union it missed."""
        if isinstance(value, dict):
            for key, entry in value.items():
                for where, leaf in (
                    ((f"{key}.{s}", v) for s, v in entry.items()) if isinstance(entry, dict) else [(key, entry)]
                ):
                    if isinstance(leaf, bool) or not isinstance(leaf, int | float):
                        raise ValueError(f"{where} must be a number, got {leaf!r}")
        return value

    def preferences(self) -> Preferences:
        table: dict[str, dict[str, float]] = {ALL_GAITS: {}}
        for key, value in self.utilities.items():
            if isinstance(value, dict):
                table[key] = dict(value)
            else:
                table[ALL_GAITS][key] = value
        return Preferences(utilities=table, **self.participants.model_dump())


def parse_preferences(raw: Mapping[str, Any], source: str = "preferences") -> Preferences:
    """Validate a parsed preferences table; a problem is one line naming `source` and the key."""
    return parse_config(dict(raw), PreferencesFile, source).preferences()


def load_preferences(path: Path) -> Preferences:
    """Read and validate a preferences file; every problem names the file and the key."""
    return parse_preferences(read_toml(path, "preferences file"), str(path))


@dataclass(frozen=True)
class Responder:
    """One simulated participant's disposition, drawn once per participant."""

    careless: bool
    lining_panel: str | None = None  # a careless liner's panel; None for everyone else


@dataclass(frozen=True)
class Answer:
    most: str  # panel, one of PANELS
    least: str
    interact: str
    reason: str


@dataclass(frozen=True)
class StudyChoices:
    """A simulated study's participants: each one's disposition and answer to every clip, drawn together.

    One draw per (participant, clip), whatever path shows the clip (the survey over HTTP, the database,
    the offline export) and in whatever order, so one seed gives the same answers on every path.
    """

    responders: tuple[Responder, ...]
    clip_ids: tuple[str, ...]  # the columns of the arrays below
    panels: tuple[tuple[str, ...], ...]  # each clip's strategies, left to right
    most: np.ndarray  # (participants, clips) panel indices into PANELS
    least: np.ndarray
    interact: np.ndarray
    reasons: np.ndarray  # (participants, clips) free text, mostly empty

    def answer(self, participant: int, clip_id: str) -> Answer:
        column = self.clip_ids.index(clip_id)
        picked = (self.most, self.least, self.interact)
        most, least, interact = (PANELS[int(a[participant, column])] for a in picked)
        return Answer(most, least, interact, str(self.reasons[participant, column]))


def draw_choices(clips: Sequence[Clip], prefs: Preferences, n: int, rng: np.random.Generator) -> StudyChoices:
    """`n` participants (`draw_responder`) and their answers to every one of `clips` (`choose_many`)."""
    responders = tuple(draw_responder(prefs, rng) for _ in range(n))
    utilities = np.array([[prefs.utility(c.gait, s) for s in c.panels] for c in clips]).reshape(len(clips), 3)
    careless = np.repeat([r.careless for r in responders], len(clips)).astype(bool)
    lining = np.repeat([panel_index(r) for r in responders], len(clips)).astype(int)
    most, least, interact = choose_many(np.tile(utilities, (n, 1)), prefs, careless, rng, lining=lining)
    shown = np.array([list(c.panels) for c in clips], dtype=object).reshape(len(clips), 3)
    chosen = np.tile(shown, (n, 1))[np.arange(most.size), most]
    reasons = np.array(written_reasons(chosen, careless, prefs, rng), dtype=object)
    return StudyChoices(
        responders=responders,
        clip_ids=tuple(c.clip_id for c in clips),
        panels=tuple(c.panels for c in clips),
        most=most.reshape(n, len(clips)),
        least=least.reshape(n, len(clips)),
        interact=interact.reshape(n, len(clips)),
        reasons=reasons.reshape(n, len(clips)),
    )


def draw_responder(prefs: Preferences, rng: np.random.Generator) -> Responder:
    if rng.random() >= prefs.careless_share:
        return Responder(careless=False)
    liner = rng.random() < prefs.careless_lining_share
    return Responder(careless=True, lining_panel=str(rng.choice(PANELS)) if liner else None)


def choose_many(
    utilities: np.ndarray,
    prefs: Preferences,
    careless: np.ndarray,
    rng: np.random.Generator,
    lining: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised choice for n trials: utilities (n, 3) by panel -> panel indices of most, least, interact.

    `lining[i]` is the careless liner's panel index, or -1 for a random clicker.
    """
    n = utilities.shape[0]
    perceived = utilities + np.asarray(prefs.position_bias) + prefs.noise * rng.gumbel(size=(n, 3))
    order = np.argsort(-perceived, axis=1)
    most, middle, least = order[:, 0], order[:, 1], order[:, 2]
    agrees = rng.random(n) < prefs.interact_agreement
    other = np.where(rng.random(n) < 0.5, middle, least)
    interact = np.where(agrees, most, other)
    clicked = rng.integers(0, 3, size=(n,))
    if lining is not None:
        clicked = np.where(lining >= 0, lining, clicked)
    return tuple(np.where(careless, clicked, answer) for answer in (most, least, interact))  # type: ignore[return-value]


def panel_index(responder: Responder) -> int:
    """A careless liner's panel as an index into PANELS; -1 for everyone else."""
    return PANELS.index(responder.lining_panel) if responder.lining_panel else -1


def written_reasons(
    most_strategy: np.ndarray, careless: np.ndarray, prefs: Preferences, rng: np.random.Generator
) -> list[str]:
    """Optional free text: some attentive participants say why they chose their most natural."""
    writes = ~careless & (rng.random(most_strategy.size) < prefs.reason_share)
    template = rng.integers(len(REASONS), size=most_strategy.size)
    return [REASONS[t].format(s=s) if w else "" for s, w, t in zip(most_strategy, writes, template, strict=True)]


def rating_lean(prefs: Preferences, block: Block, gait: str, strategy: str, baseline: str) -> dict[str, float]:
    """How far a simulated participant's ratings of `strategy`'s robot lean from each scale's centre, in points:
    its latent naturalness (the utility above the baseline's, in `gait`) times `rating_slope`, on every item
    of a sub-scale (an item with a `scale`, e.g. Godspeed's animacy and likeability); other items not at all.
    `contracts.questionnaire.form_fields` adds unit normal noise and rounds."""
    shift = prefs.rating_slope * (prefs.utility(gait, strategy) - prefs.utility(gait, baseline))
    return {item.id: shift for item in block.items if item.scale is not None}
