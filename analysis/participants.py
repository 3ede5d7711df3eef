"""Whole simulated studies from known preferences (contracts/preferences.py's choice model).

Their exports and rankings power the tests, the benchmark and the power study:
a study whose true utilities are known lets the analysis prove it recovers them.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import UTC, datetime
from itertools import permutations

import numpy as np
import pandas as pd

from analysis.rankings import Rankings
from contracts.manifest import Clip, Manifest
from contracts.preferences import (
    PAGE_LOAD_S,
    Preferences,
    StudyChoices,
    choose_many,
    draw_choices,
    rating_lean,
)
from contracts.questionnaire import QUESTIONNAIRE_COLUMNS, form_fields, number_of, parse_answers
from contracts.responses import RESPONSE_COLUMNS
from spinestudy.constants import PANELS
from spinestudy.errors import SpineStudyError
from spinestudy.questionnaires import steps, strategy_blocks
from spinestudy.study import Study

_SIMULATION_EPOCH = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)


def simulate_responses(
    manifest: Manifest, prefs: Preferences, n_participants: int, rng: np.random.Generator
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """A whole study's export (docs/responses.md) for a manifest, plus the truth behind it.

    Participants get variants round-robin (the survey's least-used rule) and a
    random trial order; their answers are contracts.preferences.draw_choices', so the
    survey's simulated participants of the same seed (survey_app.simulate) answer alike.
    Returns (responses, participants), the latter with each participant's `careless`
    flag and `lining_panel`, for tests to compare against.
    """
    if n_participants < 1:
        raise SpineStudyError(f"the number of participants must be at least 1, not {n_participants}")
    prefs.check_covers(sorted({c.gait for c in manifest.clips}), sorted({s for c in manifest.clips for s in c.panels}))
    choices = draw_choices(manifest.clips, prefs, n_participants, rng)
    responders = choices.responders
    pids = np.array([f"sim-{i:06d}" for i in range(n_participants)], dtype=object)
    groups = []
    for v in range(manifest.variants):
        members = np.arange(v, n_participants, manifest.variants)
        if members.size:
            groups.append(_variant_trials(manifest.clips_for_variant(v), v, members, choices, prefs, rng))
    trials = pd.concat(groups, ignore_index=True)
    trials.insert(0, "participant_id", pids[trials.pop("participant")])
    trials = trials[list(RESPONSE_COLUMNS)].sort_values(["participant_id", "trial_index"], ignore_index=True)
    truth = pd.DataFrame(
        {
            "participant_id": pids,
            "careless": [r.careless for r in responders],
            "lining_panel": [r.lining_panel or "" for r in responders],
        }
    )
    return trials, truth


def simulate_questionnaires(
    participants: Sequence[str], study: Study, prefs: Preferences, rng: np.random.Generator
) -> pd.DataFrame:
    """The questionnaires' tidy table (docs/responses.md) for `participants`, every enabled block answered as the
    survey's simulated participants answer it (contracts.questionnaire.form_fields), checked by the same rule;
    a block asked per strategy rates every strategy's robot, in a random order, leaning with its utility
    (contracts.preferences.rating_lean)."""
    blocks = study.survey.questionnaires
    rows = []
    for number, pid in enumerate(participants):
        at = _iso(np.array([3600.0 * number]))[0]
        pages: list[tuple[str, str, str, dict[str, float]]] = []
        for name in strategy_blocks(blocks):
            gait = study.solo_gait(name)
            for strategy in rng.permutation([study.baseline, *study.strategies]):
                lean = rating_lean(prefs, blocks[name], gait, str(strategy), study.baseline)
                pages.append((name, "after", str(strategy), lean))
        pages = [(name, "before", "", {}) for name in steps(blocks, "before")] + pages
        pages += [(name, "after", "", {}) for name in steps(blocks, "after")]
        for name, occasion, strategy, lean in pages:
            block = blocks[name]
            for answer in parse_answers(block, form_fields(block, rng, lean)):
                item = block.item(answer.item)
                kind = "" if item is None else item.type
                value = number_of(item, answer.value)
                rows.append(
                    (
                        pid,
                        "prolific",
                        name,
                        occasion,
                        strategy,
                        answer.item,
                        kind,
                        answer.value,
                        value,
                        answer.detail,
                        at,
                    )
                )
    return pd.DataFrame(rows, columns=list(QUESTIONNAIRE_COLUMNS)).astype({"value_number": "float64"})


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
    most, least, interact = choose_many(utilities, prefs, np.repeat(careless, n_c), rng, lining=np.repeat(lining, n_c))
    return clip_pos, most, least, interact


def simulate_rankings(
    manifest: Manifest,
    prefs: Preferences,
    n_participants: int,
    rng: np.random.Generator,
    strategies: Sequence[str],
    gaits: Sequence[str],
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
        clip_pos, most, least, interact = _answers(
            clips, np.zeros(members.size, bool), np.full(members.size, -1), prefs, rng
        )
        shown = np.array([[index[s] for s in c.panels] for c in clips])
        parts.append(
            (
                np.repeat(members, len(clips)),
                np.array([gait_index[c.gait] for c in clips])[clip_pos],
                shown[clip_pos],
                most,
                least,
                interact,
            )
        )
    person, gait, panels, most, least, interact = (np.concatenate(column) for column in zip(*parts, strict=True))
    return Rankings(
        participants=tuple(f"sim-{i:06d}" for i in range(n_participants)),
        gaits=tuple(gaits),
        strategies=names,
        participant=person,
        gait=gait,
        panel_strategy=panels,
        most=most,
        least=least,
        interact=interact,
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
    out = {
        scale: np.zeros((manifest.variants, len(gaits) + 1, len(names)))
        for scale in ("naturalness", "naturalness_paper")
    }
    for v in range(manifest.variants):
        sums = {scale: np.zeros((len(gaits) + 1, len(names))) for scale in out}
        shown = np.zeros((len(gaits) + 1, len(names)))
        for clip in manifest.clips_for_variant(v):
            w = (
                np.array(
                    [prefs.utility(clip.gait, s) + b for s, b in zip(clip.panels, prefs.position_bias, strict=True)]
                )
                / prefs.noise
            )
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
    choices: StudyChoices,
    prefs: Preferences,
    rng: np.random.Generator,
) -> pd.DataFrame:
    """All trials of the participants `members`, who all see the clips of one variant, in a random order."""
    n_p, n_c = members.size, len(clips)
    careless_people = np.array([choices.responders[p].careless for p in members])
    clip_pos = np.argsort(rng.random((n_p, n_c)), axis=1).ravel()  # trial_index -> clip position
    column = np.array([choices.clip_ids.index(c.clip_id) for c in clips])[clip_pos]
    person = np.repeat(members, n_c)
    most, least, interact = (a[person, column] for a in (choices.most, choices.least, choices.interact))
    panels = np.array([list(c.panels) for c in clips], dtype=object)[clip_pos]  # (n, 3)
    careless = np.repeat(careless_people, n_c)

    n = n_p * n_c
    duration = np.array([c.duration_s for c in clips])[clip_pos]
    replays = np.where(careless, 0, rng.poisson(prefs.replay_mean, n))
    latency = np.where(careless, rng.uniform(0.2, 0.6, n), rng.exponential(prefs.latency_mean_s, n))
    trial_s = PAGE_LOAD_S + duration * (1 + replays) + latency
    elapsed = np.cumsum(trial_s.reshape(n_p, n_c), axis=1).ravel()
    start_s = np.repeat(members * 60.0, n_c) + elapsed - trial_s
    rows = np.arange(n)
    return pd.DataFrame(
        {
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
            "reason": choices.reasons[person, column],
            "watched_to_end": True,
            "replays": replays,
            "answer_latency_s": latency.round(3),
            "started_at": _iso(start_s),
            "answered_at": _iso(start_s + trial_s),
            "completed": True,
            "excluded": False,
            "exclusion_reason": "",
        }
    )


def _iso(seconds: np.ndarray) -> list[str]:
    stamps = pd.Timestamp(_SIMULATION_EPOCH) + pd.to_timedelta(seconds, unit="s")
    return [t.isoformat(timespec="milliseconds").replace("+00:00", "Z") for t in stamps]
