"""Calibration: over 200 simulated studies the 95 % intervals must cover the truth 95 % of the time.

Each study has 120 participants (the held-out study's size) with position bias,
drawn from the project's choice model; each is analysed by the functions that
write scores.csv (studentised cluster bootstrap, 1000 resamples). The truth is
known exactly: the Plackett–Luce utilities are the preferences' own, and the
expected naturalness of a participant follows from the model's ranking
probabilities (`expected_scores`), averaged over the study's variants.

Coverage is counted over 12 strategy × gait cells for Plackett–Luce and
16 (the gaits and all) for naturalness: 2,400 and 3,200 intervals. Cells of one
study share its participants, so the counts are not independent; the
[93.5 %, 96.5 %] band is about 3 standard errors of a 95 % coverage either way.
Percentile intervals measured 94.4 % (PL) and 94.7 % (naturalness) on the same
design (docs/analysis.md), and lower on smaller studies.
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis import bootstrap
from analysis.participants import expected_scores, simulate_rankings
from analysis.scores import ALL_GAITS, plackett_luce_intervals, ratio_scores
from contracts.manifest import Manifest
from contracts.preferences import Preferences
from tests.analysis.study_data import BASELINE, GAITS, STRATEGIES, TRUE_UTILITIES

STUDIES = 200
PARTICIPANTS = 120
RESAMPLES = 1000
PREFS = Preferences(utilities=TRUE_UTILITIES, noise=1.0, position_bias=(0.15, 0.0, -0.15))


@pytest.mark.slow
def test_intervals_cover_the_truth_95_percent_of_the_time(manifest: Manifest) -> None:
    rng = np.random.default_rng(2026)
    everyone = simulate_rankings(manifest, PREFS, STUDIES * PARTICIPANTS, rng, STRATEGIES, GAITS)
    expected = expected_scores(manifest, PREFS, STRATEGIES, GAITS)["naturalness"]
    pl_truth = np.array([[PREFS.pl_utility(g, s, BASELINE) for s in (BASELINE, *STRATEGIES)] for g in GAITS])
    study_of = np.arange(STUDIES * PARTICIPANTS) // PARTICIPANTS
    variant_of = np.arange(STUDIES * PARTICIPANTS) % manifest.variants  # simulate_rankings' round robin
    pl_hits, natural_hits = [], []
    for study in range(STUDIES):
        r = everyone.of_participants(study_of == study)
        weights = bootstrap.resample_weights(PARTICIPANTS, RESAMPLES, rng)
        truth = expected[variant_of[study_of == study]].mean(axis=0)  # (gaits + all, strategies)
        natural = ratio_scores(r, weights).query("metric == 'naturalness'")
        gait_row = [(*GAITS, ALL_GAITS).index(g) for g in natural["gait"]]
        true = truth[gait_row, [(BASELINE, *STRATEGIES).index(s) for s in natural["strategy"]]]
        natural_hits += list((natural["ci_low"] <= true) & (true <= natural["ci_high"]))
        for g in range(len(GAITS)):
            keep = ~r.conflict & (r.gait == g)
            ci = plackett_luce_intervals(
                1 + len(STRATEGIES), r.participant[keep], r.ordered_strategies(keep), PARTICIPANTS, weights, fixed=0
            )
            pl_hits += list(((ci.low <= pl_truth[g]) & (pl_truth[g] <= ci.high))[1:])
    assert len(pl_hits) == STUDIES * 12 and len(natural_hits) == STUDIES * 16
    pl, natural = np.mean(pl_hits), np.mean(natural_hits)
    print(f"coverage over {STUDIES} studies: Plackett-Luce {pl:.2%}, naturalness {natural:.2%}")
    assert 0.935 <= pl <= 0.965
    assert 0.935 <= natural <= 0.965
