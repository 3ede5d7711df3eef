"""Godspeed's analysis: Cronbach's alpha by hand, Feldt's interval, and the planted link between a strategy's
utility and its robot's ratings recovered through the offline simulated study."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from analysis.analyse import Results, analyse
from analysis.godspeed import cronbach_alpha, feldt_interval
from analysis.outputs import write_outputs
from analysis.participants import simulate_questionnaires, simulate_responses
from contracts.manifest import Manifest
from contracts.preferences import Preferences
from spinestudy.study import Study, load_study
from tests.analysis.study_data import TRUE_UTILITIES


def test_alpha_against_a_hand_calculation() -> None:
    ratings = np.array([[1, 2, 3], [2, 3, 3], [3, 3, 4], [4, 5, 5]], dtype=float)
    # item variances (n - 1): 5/3, 4.75/3, 2.75/3, summing to 12.5/3; the sums 6, 8, 10, 14 vary by 35/3;
    # alpha = 3/2 * (1 - 12.5/35) = 0.9642857...
    assert cronbach_alpha(ratings) == pytest.approx(1.5 * (1 - 12.5 / 35))
    assert cronbach_alpha(ratings[:, :2]) == pytest.approx(2 * (1 - 9.75 / 18.75))  # sums 3, 5, 6, 9: 18.75/3
    assert np.isnan(cronbach_alpha(np.ones((4, 3))))  # no variance: undefined, not 1


def test_feldts_interval_is_the_f_quantiles_around_one_minus_alpha() -> None:
    from scipy import stats

    low, high = feldt_interval(0.8, 50, 6)
    assert low == pytest.approx(1 - 0.2 * stats.f.ppf(0.975, 49, 245))
    assert high == pytest.approx(1 - 0.2 * stats.f.ppf(0.025, 49, 245))
    assert low < 0.8 < high
    assert all(np.isnan(feldt_interval(0.8, 1, 6)))


@pytest.fixture(scope="module")
def study() -> Study:
    return load_study(Path("data/study.toml"))


@pytest.fixture(scope="module")
def planted(manifest: Manifest, study: Study) -> Results:
    """40 participants whose ratings rise a point per unit of utility above the baseline's (in walk)."""
    prefs = Preferences(utilities=TRUE_UTILITIES, rating_slope=1.0)
    frame, truth = simulate_responses(manifest, prefs, 40, np.random.default_rng(11))
    answers = simulate_questionnaires(list(truth.participant_id), study, prefs, np.random.default_rng(12))
    return analyse(frame, manifest, study, n_resamples=100, questionnaires=answers)


def test_the_planted_rating_to_naturalness_correlation_is_recovered(planted: Results, study: Study) -> None:
    assert planted.godspeed is not None
    reliability, means, correlations = planted.godspeed
    assert set(reliability.scale) == {"animacy", "likeability"}
    assert reliability.set_index("scale").loc["animacy", "items"] == 6
    assert (reliability["alpha"] > 0.7).all()  # the items share their robot's lean
    gait = study.rated_gait()
    assert gait == "walk"
    truth = TRUE_UTILITIES["walk"]
    for scale, group in means.groupby("scale"):
        order = group.sort_values("mean")["strategy"].tolist()
        assert order == sorted(order, key=lambda s: truth[s]), scale  # the means ordered as the utilities
        assert (group["ci_low"] <= group["mean"]).all() and (group["mean"] <= group["ci_high"]).all()
    walk = correlations[correlations.gait == "walk"]
    assert len(walk) == 4 and (walk["strategies"] == 5).all()  # two sub-scales x two scores
    assert (walk["r"] > 0.9).all()  # planted: the ratings follow walk's utilities, so both walk scores
    assert set(correlations.gait) == {"walk", "trot", "turn", "all"}


def test_the_godspeed_outputs_are_written(planted: Results, study: Study, tmp_path: Path) -> None:
    names = set(write_outputs(planted, study, tmp_path, notes=[]))
    assert {"godspeed.csv", "godspeed_reliability.csv", "godspeed_correlation.csv", "godspeed.png"} <= names
    html = (tmp_path / "report.html").read_text(encoding="utf-8")
    assert "Ratings of each strategy" in html and "Cronbach" in html
