"""The report's ranking: Plackett–Luce order per gait and pooled; the headline naturalness where PL is not estimable."""

import math

import numpy as np
import pandas as pd

from analysis.analyse import analyse
from analysis.participants import simulate_responses
from analysis.report import ranking
from contracts.manifest import Manifest
from contracts.preferences import Preferences
from spinestudy.study import load_study
from tests.analysis.study_data import TRUE_UTILITIES


def _scores(rows: list[tuple[str, str, str, float]]) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=["gait", "strategy", "metric", "value"])


def test_strategies_are_ranked_by_plackett_luce_utility() -> None:
    scores = _scores(
        [
            ("walk", "fixed", "pl_utility", 0.0),
            ("walk", "foot", "pl_utility", -0.4),
            ("walk", "time-opt", "pl_utility", 0.7),
            ("walk", "fixed", "best_worst", 0.9),
            ("walk", "foot", "best_worst", 0.0),
            ("walk", "time-opt", "best_worst", 0.1),
            ("trot", "fixed", "pl_utility", 0.0),
            ("trot", "foot", "pl_utility", 0.2),
            ("trot", "time-opt", "pl_utility", 0.1),
        ]
    )
    assert ranking(scores) == {
        "walk": ("pl_utility", ["time-opt", "fixed", "foot"]),
        "trot": ("pl_utility", ["foot", "time-opt", "fixed"]),
    }


def test_a_gait_without_finite_utilities_falls_back_on_the_headline_naturalness() -> None:
    # time-opt always first: its maximum-likelihood utility is infinite, the fit reports NaN; the baseline's
    # naturalness is 0 by definition, so foot (-0.2) ranks below it, whatever best-worst says
    scores = _scores(
        [
            ("walk", "fixed", "pl_utility", math.nan),
            ("walk", "foot", "pl_utility", math.nan),
            ("walk", "time-opt", "pl_utility", math.nan),
            ("walk", "foot", "naturalness", -0.2),
            ("walk", "time-opt", "naturalness", 1.0),
            ("walk", "fixed", "best_worst", -1.0),
            ("walk", "foot", "best_worst", 0.0),
            ("walk", "time-opt", "best_worst", 1.0),
        ]
    )
    assert ranking(scores) == {"walk": ("naturalness", ["time-opt", "fixed", "foot"])}


def test_the_pooled_ranking_is_the_pooled_plackett_luce_fit_and_agrees_with_pooled_naturalness(
    manifest: Manifest,
) -> None:
    # three gaits with different tastes; pooled, time-opt (0.5 mean) > foot (0.4) > fixed > stiffness and time-real
    frame, _ = simulate_responses(manifest, Preferences(utilities=TRUE_UTILITIES), 300, np.random.default_rng(6))
    scores = analyse(frame, manifest, load_study("data/study.toml"), n_resamples=100).scores
    metric, order = ranking(scores)["all"]
    assert metric == "pl_utility"
    assert order[:3] == ["time-opt", "foot", "fixed"] and set(order[3:]) == {"stiffness", "time-real"}
    natural = scores.query("gait == 'all' and metric == 'naturalness'").set_index("strategy")["value"]
    assert natural[order[0]] > natural[order[1]] > 0 > natural[order[3]] and natural[order[4]] < 0
    pl = scores.query("gait == 'all' and metric == 'pl_utility'")
    assert pl["ci_low"].notna().all() and (pl["n"] == pl["n"].iloc[0]).all()
