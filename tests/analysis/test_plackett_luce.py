"""Plackett-Luce fits and the exact rank tests behind H2."""

from __future__ import annotations

import numpy as np
import pytest

from analysis import plackett_luce
from analysis.hypotheses import exact_rank_tests


def _rankings(utilities: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n triads of random items, ranked by Gumbel-perturbed utility (top, middle, bottom)."""
    items = np.argsort(rng.random((n, utilities.size)), axis=1)[:, :3]
    perceived = utilities[items] + rng.gumbel(size=(n, 3))
    return np.take_along_axis(items, np.argsort(-perceived, axis=1), axis=1)


def test_batched_newton_reproduces_choix_on_the_full_data() -> None:
    import choix  # the reference implementation imports all of scipy

    utilities = np.array([0.0, 1.0, 0.5, -0.4, -0.9])
    ordered = _rankings(utilities, 3000, np.random.default_rng(0))
    participant = np.arange(3000) // 6
    reference = choix.ilsr_rankings(5, [tuple(r) for r in ordered.tolist()], tol=1e-12)
    reference -= reference[0]
    counts = plackett_luce.tally(participant, ordered, 500, 5)
    np.testing.assert_allclose(plackett_luce.fit(5, counts, fixed=0), reference, atol=1e-6)
    newton = plackett_luce.fit_resamples(
        5, counts.events, plackett_luce.resampled_counts(counts.counts, np.ones((1, 500))), fixed=0
    )[0]
    np.testing.assert_allclose(newton, reference, atol=1e-6)
    assert np.abs(reference - utilities).max() < 0.15


def test_robust_se_matches_the_spread_of_many_studies_when_trials_are_independent() -> None:
    """Without personal tastes the sandwich, the model's I⁻¹ and the spread of the estimates all agree."""
    utilities = np.array([0.0, 1.0, 0.5, -0.4, -0.9])
    rng = np.random.default_rng(4)
    estimates, ses = [], []
    for _ in range(150):
        ordered = _rankings(utilities, 600, rng)
        counts = plackett_luce.tally(np.arange(600) // 6, ordered, 100, 5)
        theta = plackett_luce.fit(5, counts, fixed=0)
        estimates.append(theta)
        ses.append(plackett_luce.robust_se(5, counts, np.ones((1, 100)), theta[None], theta, fixed=0)[0])
    spread, mean_se = np.std(estimates, axis=0)[1:], np.mean(ses, axis=0)[1:]
    np.testing.assert_allclose(mean_se, spread, rtol=0.15)


def test_tally_counts_each_participants_rankings() -> None:
    ordered = np.array([[0, 1, 2], [0, 1, 2], [2, 1, 0], [0, 1, 2]])
    counts = plackett_luce.tally(np.array([0, 0, 1, 1]), ordered, 2, 3)
    assert counts.events.tolist() == [[0, 1, 2], [2, 1, 0]]
    assert counts.counts.toarray().tolist() == [[2, 0], [1, 1]]


def test_plackett_luce_by_hand_on_a_symmetric_design() -> None:
    # rankings (a,b,c), (b,a,c), (c,a,b), (c,b,a) once each, c fixed at 0. By symmetry θ_a = θ_b = t; with
    # x = e^t the log-likelihood is 4t - 4 log(2x + 1) - 2 log(x + 1) + const ({a,b} choices are constant),
    # so dL/dt = 4 - 8x/(2x+1) - 2x/(x+1) = 0  <=>  2x² - x - 2 = 0  <=>  x = (1 + √17) / 4.
    ordered = np.array([[0, 1, 2], [1, 0, 2], [2, 0, 1], [2, 1, 0]])
    expected = np.log((1 + np.sqrt(17)) / 4)
    counts = plackett_luce.tally(np.zeros(4, int), ordered, 1, 3)
    np.testing.assert_allclose(plackett_luce.fit(3, counts, fixed=2), [expected, expected, 0.0], atol=1e-7)
    np.testing.assert_allclose(
        plackett_luce.fit_resamples(3, counts.events, counts.counts.toarray(), fixed=2)[0],
        [expected, expected, 0.0],
        atol=1e-9,
    )


def test_no_mle_when_a_strategy_always_wins() -> None:
    ordered = np.array([[0, 1, 2], [0, 2, 1], [0, 1, 2]])
    counts = plackett_luce.tally(np.zeros(3, int), ordered, 1, 3)
    assert np.isnan(plackett_luce.fit(3, counts, fixed=1)).all()
    assert np.isnan(plackett_luce.fit_resamples(3, counts.events, counts.counts.toarray(), fixed=1)).all()


def test_exact_spearman_p_by_hand() -> None:
    # one adjacent swap: Σd² = 2, rho = 1 - 6·2/(5·24) = 0.9. Orders with rho >= 0.9: the identity and
    # the 4 adjacent swaps, so one-sided p = 5/120; two-sided adds their 5 reverses: 10/120.
    result = exact_rank_tests(np.arange(5.0), np.array([0.0, 1, 2, 4, 3]))
    assert result.spearman_rho == pytest.approx(0.9)
    assert result.spearman_p_one_sided == pytest.approx(5 / 120)
    assert result.spearman_p_two_sided == pytest.approx(10 / 120)
    assert result.smallest_possible_p_two_sided == pytest.approx(2 / 120)


def test_exact_kendall_p_matches_scipys_exact_distribution() -> None:
    from scipy import stats

    x = np.array([0.3, -0.1, 0.5, 0.0, -0.4])
    y = np.array([1.0, 0.2, 0.4, 0.9, -2.0])
    result = exact_rank_tests(x, y)
    reference = stats.kendalltau(x, y, method="exact")
    assert result.kendall_tau == pytest.approx(reference.statistic)
    assert result.kendall_p_two_sided == pytest.approx(reference.pvalue)


def test_four_items_can_never_reach_five_percent() -> None:
    # the paper's 4 strategies: even a perfect agreement has two-sided p = 2/24
    result = exact_rank_tests(np.arange(4.0), np.arange(4.0))
    assert result.spearman_rho == 1.0 and result.kendall_tau == 1.0
    assert result.spearman_p_two_sided == pytest.approx(2 / 24)
    assert result.kendall_p_one_sided == pytest.approx(1 / 24)
