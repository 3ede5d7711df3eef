"""A legal but degenerate study: one strategy ranked first in every walk trial that shows it.

Its naturalness is exactly 1 in every participant, so the bootstrap's interval
is [1, 1]; its Plackett–Luce utility has no finite maximum, so it is reported
as not estimable with why, while the walk's other strategies are still fitted
and the baseline is 0; the achieved power is computed for every cell.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.analyse import Results, analyse
from analysis.participants import simulate_responses
from contracts.manifest import PANELS, Manifest
from contracts.preferences import Preferences
from spinestudy.study import load_study
from tests.analysis.study_data import TRUE_UTILITIES

WINNER = "foot"


@pytest.fixture(scope="module")
def results(manifest: Manifest) -> Results:
    frame, _ = simulate_responses(manifest, Preferences(utilities=TRUE_UTILITIES), 12, np.random.default_rng(3))
    for i in frame.index[(frame["gait"] == "walk") & frame["panels"].str.contains(WINNER)]:
        panel = PANELS[frame.at[i, "panels"].split("|").index(WINNER)]
        if frame.at[i, "least_natural_panel"] == panel:  # the old top moves to the bottom
            frame.loc[i, ["least_natural_panel", "least_natural_strategy"]] = frame.loc[
                i, ["most_natural_panel", "most_natural_strategy"]
            ].to_numpy()
        frame.loc[i, ["most_natural_panel", "most_natural_strategy"]] = [panel, WINNER]
    return analyse(frame, manifest, load_study(Path("data/study.toml")), n_resamples=200)


def _cell(results: Results, metric: str, strategy: str) -> pd.Series:
    s = results.scores
    return s[(s["gait"] == "walk") & (s["metric"] == metric) & (s["strategy"] == strategy)].iloc[0]


def test_a_score_every_participant_shares_has_the_bootstraps_degenerate_interval(results: Results) -> None:
    cell = _cell(results, "naturalness", WINNER)
    assert (cell["value"], cell["ci_low"], cell["ci_high"]) == (1.0, 1.0, 1.0)
    assert cell["note"] == ""


def test_an_unbeaten_strategy_is_not_estimable_and_says_why_while_the_rest_are_fitted(results: Results) -> None:
    winner = _cell(results, "pl_utility", WINNER)
    assert (
        np.isnan(winner["value"]) and winner["note"] == "not estimable: every walk trial showing foot ranked it first"
    )
    base = _cell(results, "pl_utility", "fixed")
    assert (base["value"], base["ci_low"], base["ci_high"]) == (0.0, 0.0, 0.0)
    for strategy in ("stiffness", "time-real", "time-opt"):
        cell = _cell(results, "pl_utility", strategy)
        assert np.isfinite([cell["value"], cell["ci_low"], cell["ci_high"]]).all() and cell["note"] == ""
        assert cell["ci_low"] <= cell["value"] <= cell["ci_high"]


def test_achieved_power_is_computed_for_every_cell(results: Results) -> None:
    power = results.hypotheses.power.per_gait
    assert set(power["walk"]) == {"stiffness", "foot", "time-real", "time-opt"}
    assert all(0.0 <= p <= 1.0 for gait in power.values() for p in gait.values())
    assert power["walk"]["foot"] > 0.5  # always first: a study this size sees it
