"""Recovery: participants simulated from known utilities; the analysis must find them again."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.analyse import Results, analyse
from analysis.participants import simulate_responses
from contracts.manifest import Manifest
from contracts.preferences import Preferences
from spinestudy.study import Study, load_study
from tests.analysis.study_data import TRUE_UTILITIES

# Twelve 95 % intervals all cover the truth in only about half of all simulated studies
# (0.95^12 = 0.54), so this one study's seed is one where they do; test_calibration.py
# checks the coverage rate itself over 200 studies.
STUDY_SEED = 2024
SCALE = 1.5  # utilities and noise both x 1.5: the Plackett-Luce scale is unchanged, TRUE_UTILITIES
PREFS = Preferences(
    utilities={g: {s: SCALE * u for s, u in table.items()} for g, table in TRUE_UTILITIES.items()},
    noise=SCALE,
    position_bias=(0.2, 0.0, -0.2),
    careless_share=0.1,
)


@pytest.fixture(scope="module")
def study() -> Study:
    return load_study(Path("data/study.toml"))


@pytest.fixture(scope="module")
def recovered(manifest: Manifest, study: Study) -> tuple[Results, pd.DataFrame]:
    frame, truth = simulate_responses(manifest, PREFS, 200, np.random.default_rng(STUDY_SEED))
    return analyse(frame, manifest, study, n_resamples=1000, seed=11), truth


def _truth(gait: str, study: Study) -> pd.Series:
    names = (study.baseline, *study.strategies)
    return pd.Series({s: PREFS.pl_utility(gait, s, study.baseline) for s in names})


@pytest.mark.parametrize("gait", ["walk", "trot", "turn"])
def test_recovered_ranking_matches_the_truth(recovered: tuple[Results, pd.DataFrame], study: Study, gait: str) -> None:
    scores = recovered[0].scores
    truth = _truth(gait, study).sort_values(ascending=False)
    pl = scores.query("metric == 'pl_utility' and gait == @gait").set_index("strategy")["value"]
    assert pl.sort_values(ascending=False).index.tolist() == truth.index.tolist()
    natural = scores.query("metric == 'naturalness' and gait == @gait").set_index("strategy")["value"]
    natural[study.baseline] = 0.0
    assert natural.sort_values(ascending=False).index.tolist() == truth.index.tolist()


def test_every_true_utility_lies_in_its_95_percent_interval(
    recovered: tuple[Results, pd.DataFrame], study: Study
) -> None:
    rows = recovered[0].scores.query("metric == 'pl_utility' and gait != 'all'")  # pooled: no single truth
    for row in rows.itertuples():
        true = PREFS.pl_utility(row.gait, row.strategy, study.baseline)
        assert row.ci_low <= true <= row.ci_high, (
            f"{row.gait}/{row.strategy}: {true} not in [{row.ci_low}, {row.ci_high}]"
        )


def test_careless_responders_are_exactly_the_excluded(recovered: tuple[Results, pd.DataFrame]) -> None:
    results, truth = recovered
    excluded = set(results.exclusions.loc[results.exclusions["excluded"], "participant_id"])
    careless = set(truth.loc[truth["careless"], "participant_id"])
    assert len(careless) > 10
    assert excluded == careless
    liners = set(truth.loc[truth["lining_panel"] != "", "participant_id"])
    lining = results.exclusions.set_index("participant_id")["reason"].str.contains("position-lining")
    assert set(lining[lining].index) == liners


def test_position_bias_is_recovered(recovered: tuple[Results, pd.DataFrame]) -> None:
    # the simulated bias on the Plackett-Luce scale: L +0.2/1.5, R -0.2/1.5, the middle panel fixed at 0
    rows = recovered[0].position_bias.query("gait == 'all' and metric == 'pl_utility'").set_index("panel")
    for panel, true in {"L": 0.2 / SCALE, "M": 0.0, "R": -0.2 / SCALE}.items():
        assert rows.at[panel, "ci_low"] <= true <= rows.at[panel, "ci_high"]


def test_h1_recovers_the_simulated_agreement(recovered: tuple[Results, pd.DataFrame]) -> None:
    h1 = recovered[0].hypotheses.H1
    assert h1.ci_low <= PREFS.interact_agreement <= h1.ci_high
    assert h1.verdict == "supported"


def test_split_half_reliability_separates_real_from_absent_preferences(
    recovered: tuple[Results, pd.DataFrame], manifest: Manifest, study: Study
) -> None:
    assert recovered[0].hypotheses.reliability["all"] > 0.9
    indifferent = Preferences(utilities={"*": {s: 0.0 for s in (study.baseline, *study.strategies)}})
    frame, _ = simulate_responses(manifest, indifferent, 200, np.random.default_rng(5))
    reliability = analyse(frame, manifest, study, n_resamples=50).hypotheses.reliability
    assert abs(reliability["all"]) < 0.5  # halves agree only by chance (|r| up to ~0.45 over seeds)
