"""Simulated participants: choices drawn from known preferences.

They power the demo, the tests and the benchmark: a study whose true
utilities are known lets the analysis prove it recovers them.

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

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from itertools import permutations
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis.rankings import Rankings
from analysis.responses import RESPONSE_COLUMNS
from spinestudy.constants import PANELS
from spinestudy.errors import SpineStudyError
from spinestudy.tomlfile import read_toml, reject_unknown_keys
from survey_app.manifest import Clip, Manifest

ALL_GAITS = "*"  # key of the utilities that apply to every gait unless overridden
_REASONS = (
    "the {s} one moves most like a real animal",
    "the {s} one looks smooth and relaxed",
    "the {s} one's back moves the way a dog's does",
)
_SIMULATION_EPOCH = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)
_PAGE_LOAD_S = 1.5  # from the trial page load to the first play


@dataclass(frozen=True)
class Preferences:
    """What simulated participants like; read from a preferences TOML file (docs/analysis.md).

    `utilities[gait][strategy]`; the gait `"*"` holds defaults for every gait.
    """

    utilities: Mapping[str, Mapping[str, float]]
    noise: float = 1.0  # Gumbel scale, in utility units
    position_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)  # L, M, R, in utility units
    careless_share: float = 0.0
    careless_lining_share: float = 0.5  # of the careless, the share who always click one panel
    interact_agreement: float = 0.977  # P(would-interact == most natural) for attentive participants
    reason_share: float = 0.2  # P(an attentive participant writes a reason)
    latency_mean_s: float = 3.0  # attentive answer latency after the clip ends (exponential)
    replay_mean: float = 0.3  # attentive replays per trial (Poisson)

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


def load_preferences(path: Path) -> Preferences:
    """Read and validate a preferences file; every problem names the file and the field."""
    raw = read_toml(path, "preferences file")
    try:
        return parse_preferences(raw)
    except SpineStudyError as err:
        raise SpineStudyError(f"{path}: {err}") from None


def parse_preferences(raw: Mapping[str, Any]) -> Preferences:
    unknown = sorted(set(raw) - {"participants", "utilities"})
    if unknown:
        raise SpineStudyError(f"unknown table(s) {', '.join(unknown)}; valid: participants, utilities")
    body = dict(raw.get("participants", {}))
    known = {
        "noise", "position_bias", "careless_share", "careless_lining_share",
        "interact_agreement", "reason_share", "latency_mean_s", "replay_mean",
    }
    reject_unknown_keys(body, known, "[participants]")
    values: dict[str, Any] = {}
    for key, value in body.items():
        if key == "position_bias":
            if not isinstance(value, list) or len(value) != 3:
                raise SpineStudyError("participants.position_bias must be a list of 3 numbers (L, M, R)")
            values[key] = tuple(_number(v, "participants.position_bias") for v in value)
        else:
            values[key] = _number(value, f"participants.{key}")
    utilities = _utilities(raw.get("utilities"))
    prefs = Preferences(utilities=utilities, **values)
    if prefs.noise <= 0:
        raise SpineStudyError(f"participants.noise must be positive, not {prefs.noise}")
    for key in ("careless_share", "careless_lining_share", "interact_agreement", "reason_share"):
        share = getattr(prefs, key)
        if not 0 <= share <= 1:
            raise SpineStudyError(f"participants.{key} must lie in [0, 1], not {share}")
    for key in ("latency_mean_s", "replay_mean"):
        if getattr(prefs, key) < 0:
            raise SpineStudyError(f"participants.{key} must not be negative")
    return prefs


def _utilities(raw: Any) -> dict[str, dict[str, float]]:
    """`[utilities]` holds strategy = number defaults and `[utilities.<gait>]` overrides."""
    if not isinstance(raw, dict) or not raw:
        raise SpineStudyError("[utilities] must give a utility per strategy")
    table: dict[str, dict[str, float]] = {ALL_GAITS: {}}
    for key, value in raw.items():
        if isinstance(value, dict):
            table[key] = {s: _number(v, f"utilities.{key}.{s}") for s, v in value.items()}
        else:
            table[ALL_GAITS][key] = _number(value, f"utilities.{key}")
    return table


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SpineStudyError(f"{where} must be a finite number, not {value!r}")
    return float(value)


def draw_responder(prefs: Preferences, rng: np.random.Generator) -> Responder:
    if rng.random() >= prefs.careless_share:
        return Responder(careless=False)
    liner = rng.random() < prefs.careless_lining_share
    return Responder(careless=True, lining_panel=str(rng.choice(PANELS)) if liner else None)


def choose(
    panels: Sequence[str], gait: str, prefs: Preferences, responder: Responder, rng: np.random.Generator
) -> Answer:
    """One trial's answers: the panels' strategies, left to right, shown in `gait`."""
    if len(panels) != 3:
        raise SpineStudyError(f"a triad has 3 panels, not {len(panels)}: {list(panels)}")
    utilities = np.array([[prefs.utility(gait, s) for s in panels]])
    most, least, interact = choose_many(utilities, prefs, np.array([responder.careless]), rng,
                                        lining=np.array([_panel_index(responder)]))
    reason = _reasons(np.array([panels[most[0]]]), np.array([responder.careless]), prefs, rng)[0]
    return Answer(PANELS[most[0]], PANELS[least[0]], PANELS[interact[0]], reason)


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
    clicked = np.asarray(rng.integers(0, 3, size=n))
    if lining is not None:
        clicked = np.where(lining >= 0, lining, clicked)
    return tuple(np.where(careless, clicked, answer) for answer in (most, least, interact))  # type: ignore[return-value]


def _panel_index(responder: Responder) -> int:
    return PANELS.index(responder.lining_panel) if responder.lining_panel else -1


def _reasons(
    most_strategy: np.ndarray, careless: np.ndarray, prefs: Preferences, rng: np.random.Generator
) -> list[str]:
    """Optional free text: some attentive participants say why they chose their most natural."""
    writes = ~careless & (rng.random(most_strategy.size) < prefs.reason_share)
    template = rng.integers(len(_REASONS), size=most_strategy.size)
    return [_REASONS[t].format(s=s) if w else "" for s, w, t in zip(most_strategy, writes, template, strict=True)]


def simulate_responses(
    manifest: Manifest, prefs: Preferences, n_participants: int, rng: np.random.Generator
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """A whole study's export (docs/responses.md) for a manifest, plus the truth behind it.

    Participants get variants round-robin (the survey's least-used rule) and a
    random trial order. Returns (responses, participants), the latter with
    each participant's `careless` flag and `lining_panel`, for tests to compare against.
    """
    if n_participants < 1:
        raise SpineStudyError(f"the number of participants must be at least 1, not {n_participants}")
    prefs.check_covers(sorted({c.gait for c in manifest.clips}), sorted({s for c in manifest.clips for s in c.panels}))
    responders = [draw_responder(prefs, rng) for _ in range(n_participants)]
    pids = np.array([f"sim-{i:06d}" for i in range(n_participants)], dtype=object)
    groups = []
    for v in range(manifest.variants):
        members = np.arange(v, n_participants, manifest.variants)
        if members.size:
            groups.append(_variant_trials(manifest.clips_for_variant(v), v, members, responders, prefs, rng))
    trials = pd.concat(groups, ignore_index=True)
    trials.insert(0, "participant_id", pids[trials.pop("participant")])
    trials = trials[RESPONSE_COLUMNS].sort_values(["participant_id", "trial_index"], ignore_index=True)
    truth = pd.DataFrame({
        "participant_id": pids,
        "careless": [r.careless for r in responders],
        "lining_panel": [r.lining_panel or "" for r in responders],
    })
    return trials, truth


def _answers(
    clips: list[Clip], careless: np.ndarray, lining: np.ndarray, prefs: Preferences, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Trial order and answers of participants who all see `clips` (one variant), flattened per trial.

    Returns the clip position of each trial and the panel indices of most, least and interact.
    """
    n_p, n_c = careless.size, len(clips)
    order = np.argsort(rng.random((n_p, n_c)), axis=1)  # trial_index -> clip position
    clip_pos = order.ravel()
    utilities = np.array([[prefs.utility(c.gait, s) for s in c.panels] for c in clips])[clip_pos]
    most, least, interact = choose_many(utilities, prefs, np.repeat(careless, n_c), rng,
                                        lining=np.repeat(lining, n_c))
    return clip_pos, most, least, interact


def simulate_rankings(
    manifest: Manifest, prefs: Preferences, n_participants: int, rng: np.random.Generator,
    strategies: Sequence[str], gaits: Sequence[str],
) -> Rankings:
    """Attentive participants' answers straight as Rankings, without the export's text and timestamps.

    The same choice model and variant rotation as `simulate_responses`, for
    studies simulated by the thousand (the power analysis): no careless
    responders, so no one the exclusion rules would remove.
    """
    names = (manifest.baseline, *strategies)
    index = {name: i for i, name in enumerate(names)}
    gait_index = {g: i for i, g in enumerate(gaits)}
    parts = []
    for v in range(manifest.variants):
        members = np.arange(v, n_participants, manifest.variants)
        if not members.size:
            continue
        clips = manifest.clips_for_variant(v)
        clip_pos, most, least, interact = _answers(clips, np.zeros(members.size, bool),
                                                   np.full(members.size, -1), prefs, rng)
        shown = np.array([[index[s] for s in c.panels] for c in clips])
        parts.append((np.repeat(members, len(clips)), np.array([gait_index[c.gait] for c in clips])[clip_pos],
                      shown[clip_pos], most, least, interact))
    person, gait, panels, most, least, interact = (np.concatenate(column) for column in zip(*parts, strict=True))
    return Rankings(
        participants=tuple(f"sim-{i:06d}" for i in range(n_participants)), gaits=tuple(gaits), strategies=names,
        participant=person, gait=gait, panel_strategy=panels, most=most, least=least, interact=interact,
    )


def expected_scores(
    manifest: Manifest, prefs: Preferences, strategies: Sequence[str], gaits: Sequence[str]
) -> dict[str, np.ndarray]:
    """An attentive participant's expected naturalness on both scales, per variant: (variants, gaits + all, strategies).

    Exact under the choice model: each clip's six rankings have Plackett–Luce
    probabilities, and a panel's rank value is +1 on top, 0 in the middle, −1 at
    the bottom; "naturalness" averages sign(v_s − v_b), "naturalness_paper"
    (v_s − v_b) / 2. A participant's score is the mean over their variant's
    clips, so the study's true score is the mean of these over its participants' variants.
    """
    names = (manifest.baseline, *strategies)
    orders = np.array(list(permutations(range(3))))  # (6, 3) panels top, middle, bottom
    value = np.empty((6, 3))
    value[np.arange(6)[:, None], orders] = [1.0, 0.0, -1.0]
    out = {scale: np.zeros((manifest.variants, len(gaits) + 1, len(names))) for scale in ("naturalness", "naturalness_paper")}
    for v in range(manifest.variants):
        sums = {scale: np.zeros((len(gaits) + 1, len(names))) for scale in out}
        shown = np.zeros((len(gaits) + 1, len(names)))
        for clip in manifest.clips_for_variant(v):
            w = np.array([prefs.utility(clip.gait, s) + b for s, b in zip(clip.panels, prefs.position_bias, strict=True)]) / prefs.noise
            e = np.exp(w - w.max())[orders]
            p = e[:, 0] / e.sum(axis=1) * e[:, 1] / e[:, 1:].sum(axis=1)  # (6,) Plackett–Luce probabilities
            b = clip.panels.index(manifest.baseline)
            for k, strategy in enumerate(clip.panels):
                if k == b:
                    continue
                diff = value[:, k] - value[:, b]
                for g in (gaits.index(clip.gait), len(gaits)):
                    sums["naturalness"][g, names.index(strategy)] += p @ np.sign(diff)
                    sums["naturalness_paper"][g, names.index(strategy)] += p @ diff / 2
                    shown[g, names.index(strategy)] += 1
        for scale in out:
            out[scale][v] = np.divide(sums[scale], shown, out=np.full_like(shown, np.nan), where=shown > 0)
    return out


def _variant_trials(
    clips: list[Clip],
    variant: int,
    members: np.ndarray,
    responders: list[Responder],
    prefs: Preferences,
    rng: np.random.Generator,
) -> pd.DataFrame:
    """All trials of the participants `members`, who all see the clips of one variant."""
    n_p, n_c = members.size, len(clips)
    careless_people = np.array([responders[p].careless for p in members])
    clip_pos, most, least, interact = _answers(clips, careless_people,
                                               np.array([_panel_index(responders[p]) for p in members]), prefs, rng)
    panels = np.array([list(c.panels) for c in clips], dtype=object)[clip_pos]  # (n, 3)
    careless = np.repeat(careless_people, n_c)

    n = n_p * n_c
    duration = np.array([c.duration_s for c in clips])[clip_pos]
    replays = np.where(careless, 0, rng.poisson(prefs.replay_mean, n))
    latency = np.where(careless, rng.uniform(0.2, 0.6, n), rng.exponential(prefs.latency_mean_s, n))
    trial_s = _PAGE_LOAD_S + duration * (1 + replays) + latency
    elapsed = np.cumsum(trial_s.reshape(n_p, n_c), axis=1).ravel()
    start_s = np.repeat(members * 60.0, n_c) + elapsed - trial_s
    rows = np.arange(n)
    return pd.DataFrame({
        "participant": np.repeat(members, n_c),
        "platform": "anonymous",
        "clip_id": np.array([c.clip_id for c in clips], dtype=object)[clip_pos],
        "gait": np.array([c.gait for c in clips], dtype=object)[clip_pos],
        "triad": np.array([c.triad for c in clips], dtype=object)[clip_pos],
        "trial_index": np.tile(np.arange(n_c), n_p),
        "variant": variant,
        "panels": ["|".join(p) for p in panels],
        "most_natural_panel": np.array(PANELS)[most],
        "least_natural_panel": np.array(PANELS)[least],
        "interact_panel": np.array(PANELS)[interact],
        "most_natural_strategy": panels[rows, most],
        "least_natural_strategy": panels[rows, least],
        "interact_strategy": panels[rows, interact],
        "reason": _reasons(panels[rows, most], careless, prefs, rng),
        "watched_to_end": True,
        "replays": replays,
        "answer_latency_s": latency.round(3),
        "started_at": _iso(start_s),
        "answered_at": _iso(start_s + trial_s),
        "completed": True,
        "excluded": False,
        "exclusion_reason": "",
    })


def _iso(seconds: np.ndarray) -> list[str]:
    stamps = pd.Timestamp(_SIMULATION_EPOCH) + pd.to_timedelta(seconds, unit="s")
    return [t.isoformat(timespec="milliseconds").replace("+00:00", "Z") for t in stamps]
