"""The whole analysis of one study's responses, as data (no files, no plots).

exclusions -> rankings of the included trials -> scores, position effects,
reliability and hypotheses, all sharing one set of bootstrap resamples.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from analysis import bootstrap, hypotheses, positions, power, reliability, scores
from analysis.cot import FILMED_RUNS, cot_at_commands
from analysis.defaults import DEFAULT_RESAMPLES, REAL_DOG
from analysis.exclusions import exclusions, rule_counts
from analysis.familiarity import familiarity_table
from analysis.godspeed import godspeed_tables
from analysis.power import AchievedPower, PowerNotComputed
from analysis.questionnaires import check_questionnaires, demographics_table
from analysis.rankings import encode
from analysis.reasons import reason_tables
from analysis.responses import check_responses
from analysis.summary import BootstrapUsed, ParticipantCounts, RuleApplied, Summary
from contracts.manifest import Manifest
from contracts.preferences import Preferences
from spinestudy.errors import SpineStudyError
from spinestudy.questionnaires import strategy_blocks
from spinestudy.study import Study

DEFAULT_SPLITS = 200


@dataclass(frozen=True)
class Results:
    scores: pd.DataFrame  # scores.csv
    position_bias: pd.DataFrame  # position_bias.csv
    exclusions: pd.DataFrame  # exclusions.csv
    hypotheses: Summary  # hypotheses.json
    cot: pd.DataFrame | None  # the sweep's table, when given
    reasons: pd.DataFrame = field(default_factory=pd.DataFrame)  # reasons.csv
    reason_examples: pd.DataFrame = field(default_factory=pd.DataFrame)  # reason_examples.csv
    demographics: pd.DataFrame | None = None  # demographics.csv, when questionnaire answers were given
    familiarity: pd.DataFrame | None = None  # familiarity.csv, likewise
    godspeed: tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame] | None = None  # reliability, means, correlations


def analyse(
    responses: pd.DataFrame,
    manifest: Manifest,
    study: Study,
    cot: pd.DataFrame | None = None,
    n_resamples: int = DEFAULT_RESAMPLES,
    seed: int | None = None,
    real_dog: str = REAL_DOG,
    filmed_cot: pd.DataFrame | None = None,
    filmed_source: str = FILMED_RUNS,
    questionnaires: pd.DataFrame | None = None,
) -> Results:
    """`cot` is a sweep's table (read_cot); without one, `filmed_cot` (gait, strategy, cot) of the filmed runs
    (or of the outside clips, as `filmed_source` says); `questionnaires` the questionnaires' tidy table
    (analysis.questionnaires), when there is one."""
    if real_dog not in study.strategies:
        raise SpineStudyError(
            f"the real-dog strategy {real_dog!r} is not one of the study's: {', '.join(study.strategies)}"
        )
    if manifest.baseline != study.baseline:
        raise SpineStudyError(f"the manifest's baseline {manifest.baseline!r} is not the study's {study.baseline!r}")
    frame = check_responses(responses, manifest)
    excluded = exclusions(frame, manifest, study.exclusion)
    included = frame[frame["participant_id"].isin(excluded.loc[~excluded["excluded"], "participant_id"])]
    if included.empty:
        removed = sorted(((n, rule) for rule, n in rule_counts(excluded).items() if n), key=lambda x: -x[0])
        by_rule = ", ".join(f"{rule}: {n}" for n, rule in removed)
        raise SpineStudyError(f"all {len(excluded)} participants are excluded ({by_rule}); nothing left to analyse")
    r = encode(included, study.baseline, study.strategies, tuple(study.gaits))
    rng = np.random.default_rng(study.seed if seed is None else seed)
    weights = bootstrap.resample_weights(len(r.participants), n_resamples, rng)
    at_commands: pd.DataFrame | None
    if cot is not None:
        at_commands, cot_source = cot_at_commands(cot, study), "the sweep's stable runs at the filmed commands (--cot)"
    else:
        at_commands, cot_source = filmed_cot, filmed_source
    h3, h4 = hypotheses.h3_h4_extremes(r, weights, real_dog)
    score_rows = scores.score_table(r, weights)
    position_rows = positions.position_table(r, weights)
    h1 = hypotheses.h1_interaction(r, weights)
    try:
        fitted = power.preferences_from_results(
            score_rows, position_rows, h1.share, float(excluded["excluded"].mean()), study
        )
    except SpineStudyError:
        fitted = None  # the report says why there is no achieved power
    summary = Summary(
        study=study.name,
        baseline=study.baseline,
        participants=ParticipantCounts(
            total=len(excluded),
            included=len(r.participants),
            excluded=int(excluded["excluded"].sum()),
            incomplete=int((~frame.groupby("participant_id")["completed"].all()).sum()),
        ),
        trials_analysed=r.n_trials,
        exclusion_rules=_rules_applied(study, excluded),
        bootstrap=BootstrapUsed(resamples=n_resamples, unit="participant", ci=bootstrap.CI_LEVEL),
        reliability=reliability.split_half_reliability(r, DEFAULT_SPLITS, rng),
        H1=h1,
        H2=hypotheses.h2_efficiency(r, weights, at_commands, cot_source),
        H3=h3,
        H4=h4,
        power=_achieved_power(manifest, study, fitted, len(r.participants), rng),
    )
    reasons, examples = reason_tables(included, r.strategies, study.seed if seed is None else seed)
    blocks = study.survey.questionnaires
    answers = None if questionnaires is None else check_questionnaires(questionnaires, "the questionnaires' table")
    return Results(
        scores=score_rows,
        position_bias=position_rows,
        exclusions=excluded,
        hypotheses=summary,
        cot=cot,
        reasons=reasons,
        reason_examples=examples,
        demographics=None if answers is None else demographics_table(answers, set(r.participants), blocks),
        familiarity=None if answers is None else familiarity_table(r, answers, blocks),
        godspeed=None
        if answers is None or not strategy_blocks(blocks)
        else godspeed_tables(answers, blocks, r.participants, weights, score_rows, r.strategies),
    )


def _achieved_power(
    manifest: Manifest, study: Study, fitted: Preferences | None, n: int, rng: np.random.Generator
) -> AchievedPower | PowerNotComputed:
    if fitted is None:
        return PowerNotComputed(
            "not computed: a Plackett–Luce utility is not estimable, so no preferences reproduce the study"
        )
    return power.achieved_power(manifest, study, fitted, n, rng)


def _rules_applied(study: Study, excluded: pd.DataFrame) -> tuple[RuleApplied, ...]:
    rules = study.exclusion
    settings = {
        "same-most-least": (
            rules.same_most_least_min_trials > 0,
            f"the same robot chosen most and least natural in >= {rules.same_most_least_min_trials} trials",
        ),
        "not-watched": (rules.require_watched_to_end, "a clip answered without being watched to the end"),
        "speeder": (
            rules.speeder_fraction > 0,
            f"the trials' summed page-load-to-answer time below {rules.speeder_fraction:g} x their clips' "
            "summed durations (attention checks in neither)",
        ),
        "missing-timing": (
            rules.speeder_fraction > 0,
            "a blank trial start or answer time, so the speeder rule cannot be checked",
        ),
        "position-lining": (
            rules.position_lining_share > 0,
            f"the same panel chosen most natural in >= {rules.position_lining_share:.0%} of trials",
        ),
        "duplicate-platform-id": (rules.exclude_duplicate_platform_ids, "a platform id seen in more than one session"),
        "failed-attention": (
            rules.failed_attention_checks_min > 0,
            f"at least {rules.failed_attention_checks_min} failed attention check(s)",
        ),
    }
    removed = rule_counts(excluded)
    return tuple(
        RuleApplied(rule=name, applied=on, description=text, removed=removed.get(name, 0))
        for name, (on, text) in settings.items()
    )
