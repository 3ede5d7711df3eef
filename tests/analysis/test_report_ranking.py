"""The report's ranking line: Plackett–Luce order, or best–worst where a utility is not estimable."""

import math

import pandas as pd

from analysis.report import ranking


def _scores(rows: list[tuple[str, str, str, float]]) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=["gait", "strategy", "metric", "value"])


def test_strategies_are_ranked_by_plackett_luce_utility() -> None:
    scores = _scores([
        ("walk", "fixed", "pl_utility", 0.0), ("walk", "foot", "pl_utility", -0.4), ("walk", "time-opt", "pl_utility", 0.7),
        ("walk", "fixed", "best_worst", 0.9), ("walk", "foot", "best_worst", 0.0), ("walk", "time-opt", "best_worst", 0.1),
        ("trot", "fixed", "pl_utility", 0.0), ("trot", "foot", "pl_utility", 0.2), ("trot", "time-opt", "pl_utility", 0.1),
    ])
    assert ranking(scores) == {"walk": ("pl_utility", ["time-opt", "fixed", "foot"]),
                               "trot": ("pl_utility", ["foot", "time-opt", "fixed"])}


def test_a_gait_without_finite_utilities_falls_back_on_best_worst() -> None:
    # time-opt always first: its maximum-likelihood utility is infinite, the fit reports NaN
    scores = _scores([
        ("walk", "fixed", "pl_utility", math.nan), ("walk", "foot", "pl_utility", math.nan),
        ("walk", "time-opt", "pl_utility", math.nan),
        ("walk", "fixed", "best_worst", -1.0), ("walk", "foot", "best_worst", 0.0), ("walk", "time-opt", "best_worst", 1.0),
    ])
    assert ranking(scores) == {"walk": ("best_worst", ["time-opt", "foot", "fixed"])}
