"""Naturalness by questionnaire group, e.g. dog owners against everyone else: exploratory, never a hypothesis.

For each single-choice or Likert item of a block not asked per strategy, the
analysed participants are grouped by their answer ("Prefer not to say" and no
answer left out, groups of fewer than `MIN_GROUP` dropped). Per strategy the
score is each participant's own baseline-relative naturalness, pooled over
gaits (the mean over their trials showing it, +1 above the baseline, -1
below), averaged per group; the groups are compared by a Mann-Whitney U test
(two groups) or a Kruskal-Wallis test (more), two-sided, on those
participant scores. Nothing is corrected for the many comparisons: the table
suggests questions for a confirmatory study, it answers none.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.questionnaires import latest_answers
from analysis.rankings import Rankings
from analysis.scores import ALL_GAITS, tally
from contracts.questionnaire import PREFER_NOT
from spinestudy.questionnaires import Block

MIN_GROUP = 2
FAMILIARITY_COLUMNS = ["item", "group", "strategy", "participants", "naturalness", "test", "statistic", "p"]
GROUPING_TYPES = ("single", "likert")


def participant_naturalness(r: Rankings) -> pd.DataFrame:
    """(participant, strategy) -> the participant's baseline-relative naturalness pooled over gaits; NaN where
    they never saw the strategy. The baseline has no column."""
    t = tally(r)
    labels = t.grid.labels()
    columns = {
        strategy: np.where(t.natural_shown[:, i] > 0, t.natural_mean[:, i], np.nan)
        for i, (gait, strategy) in enumerate(labels)
        if gait == ALL_GAITS and strategy != r.strategies[0]
    }
    return pd.DataFrame(columns, index=list(r.participants))


def familiarity_table(r: Rankings, answers: pd.DataFrame, blocks: dict[str, Block]) -> pd.DataFrame:
    scores = participant_naturalness(r)
    latest = latest_answers(answers, set(r.participants))
    rows = []
    for name, block in blocks.items():
        for item in block.items:
            if item.type not in GROUPING_TYPES:
                continue
            given = latest[(latest["block"] == name) & (latest["item"] == item.id)]
            given = given[~given["value"].isin(["", PREFER_NOT])]
            groups = {value: list(people) for value, people in given.groupby("value")["participant_id"]}
            groups = {value: people for value, people in groups.items() if len(people) >= MIN_GROUP}
            if len(groups) < 2:
                continue
            for strategy in scores.columns:
                samples = {value: scores.loc[people, strategy].dropna() for value, people in groups.items()}
                samples = {value: sample for value, sample in samples.items() if len(sample)}
                test, statistic, p = _compare(list(samples.values()))
                for value, sample in samples.items():
                    label = f"{name}.{item.id}"
                    rows.append([label, value, strategy, len(sample), float(sample.mean()), test, statistic, p])
    return pd.DataFrame(rows, columns=FAMILIARITY_COLUMNS)


def _compare(samples: list[pd.Series]) -> tuple[str, float, float]:
    """The two-sided rank test of the groups; none when there is one group, or every score is the same."""
    from scipy import stats  # 0.4 s to import: loaded where it is used, so importing the analysis is quick

    if len(samples) < 2 or np.ptp(np.concatenate([sample.to_numpy() for sample in samples])) == 0:
        return "", np.nan, np.nan
    if len(samples) == 2:
        result = stats.mannwhitneyu(samples[0], samples[1], alternative="two-sided")
        return "Mann-Whitney U", float(result.statistic), float(result.pvalue)
    several = stats.kruskal(*samples)
    return "Kruskal-Wallis H", float(several.statistic), float(several.pvalue)
