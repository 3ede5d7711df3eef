"""Plackett-Luce utilities, with one item fixed at 0 (the baseline, or the middle panel).

A trial ranked top > middle > bottom has likelihood
    exp(θ_top) / Σ_{top,mid,bot} exp(θ) · exp(θ_mid) / Σ_{mid,bot} exp(θ)
(Plackett 1975; Luce 1959). The likelihood depends on the data only through
how often each distinct ranking occurs, and a design has few of them (36 per
gait for 5 strategies), so the maximum-likelihood fit is batched Newton steps
on those counts: the point estimate and every bootstrap resample (a row of
counts each) cost a few (B, 72, 5) array operations, whatever the number of
participants. choix's I-LSR (Maystre & Grossglauser 2015) fits the same
likelihood but takes one Python tuple per trial and no weights: about 2 s per
fit at 10,000 participants, ×100 this solver, and no way to batch the
resamples (bench/plackett_luce.py, docs/analysis.md); it stays a dev
dependency, the reference the tests compare against (equal to 1e-6).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

METHOD = (
    "Fitted per gait and pooled over all gaits to the ranked trials (most ≠ least), the baseline fixed at 0, "
    "by maximum likelihood: batched Newton steps on the counts of each distinct ranking, the same solver for "
    "the point estimate and every bootstrap resample. A strategy ranked first (or last) in every trial of a "
    "gait has no finite utility and is reported as not estimable; the gait's others are fitted to the trials "
    "without it. Panel-position effects are fitted apart by the same model."
)  # the report's words for this fit (analysis/method.py)
_MAX_NEWTON_STEPS = 60
_MAX_STEP = 2.0  # per Newton step, in utility units: keeps early steps from overshooting
_DIVERGED = 15.0  # |θ| beyond this means the MLE does not exist (an item always wins or loses)


@dataclass(frozen=True)
class RankingCounts:
    """How often each participant gave each distinct ranking (top, middle, bottom item indices)."""

    events: np.ndarray  # (E, 3)
    counts: sparse.csr_matrix  # (participants, E); a participant gives few of the E rankings


def tally(participant: np.ndarray, ordered: np.ndarray, n_participants: int, n_items: int) -> RankingCounts:
    """Count rankings `ordered` (n, 3) per participant."""
    code = (ordered[:, 0] * n_items + ordered[:, 1]) * n_items + ordered[:, 2]
    distinct, event = np.unique(code, return_inverse=True)
    events = np.stack([distinct // (n_items * n_items), distinct // n_items % n_items, distinct % n_items], axis=1)
    ones = np.ones(participant.size)
    counts = sparse.csr_matrix((ones, (participant, event.ravel())), shape=(n_participants, distinct.size))
    return RankingCounts(events=events, counts=counts)


def fit(n_items: int, counts: RankingCounts, fixed: int) -> np.ndarray:
    """Maximum-likelihood utilities of all the counted rankings, θ[fixed] = 0; NaN if none exists."""
    if counts.events.shape[0] == 0 or not _estimable(n_items, counts.events):
        return np.full(n_items, np.nan)
    total = np.asarray(counts.counts.sum(axis=0))
    theta: np.ndarray = fit_resamples(n_items, counts.events, total, fixed)[0]
    return theta


def fit_resamples(
    n_items: int, events: np.ndarray, counts: np.ndarray, fixed: int, start: np.ndarray | None = None
) -> np.ndarray:
    """(B, n_items) maximum-likelihood utilities for each row of ranking counts (B, E); NaN where none exists."""
    n_resamples = counts.shape[0]
    sets, chosen = _choice_sets(events, n_items)  # (J, n) membership, (J,) chosen item
    set_counts = np.concatenate([counts, counts], axis=1)  # each ranking gives a 3-way and a 2-way choice
    wins = set_counts @ np.eye(n_items)[chosen]  # (B, n)
    free = np.array([i for i in range(n_items) if i != fixed])
    theta = np.zeros((n_resamples, n_items)) if start is None else np.tile(np.nan_to_num(start), (n_resamples, 1))
    converged = np.zeros(n_resamples, dtype=bool)
    for _ in range(_MAX_NEWTON_STEPS):
        active = np.flatnonzero(~converged)  # converged resamples are left alone
        p = _probabilities(theta[active], sets)
        expected = _expected(set_counts[active], p)
        grad = wins[active] - expected
        info = _information(set_counts[active], p, expected)
        step = np.linalg.solve(info[:, free][:, :, free] + 1e-9 * np.eye(free.size), grad[:, free, None])[..., 0]
        step = np.clip(step, -_MAX_STEP, _MAX_STEP)
        theta[np.ix_(active, free)] += step
        converged[active] = np.abs(step).max(axis=1) < 1e-9
        if converged.all():
            break
    unseen = (set_counts @ sets)[:, free].min(axis=1) == 0  # an item never shown has no estimate
    theta[~converged | unseen | (np.abs(theta).max(axis=1) > _DIVERGED)] = np.nan
    return theta


def robust_se(
    n_items: int, counts: RankingCounts, weights: np.ndarray, theta: np.ndarray, point: np.ndarray, fixed: int
) -> np.ndarray:
    """(B, n_items) cluster-robust (sandwich) standard errors of `theta` (B, n_items), participants as clusters.

    `weights` (B, participants) say how often each participant was drawn. The
    variance is I⁻¹ M I⁻¹: I the Fisher information at θ (B rows) and M = m/(m−1)
    times the weighted covariance of the participants' score vectors s_p, m the
    participants drawn. It stays right when one participant's trials are
    correlated (a taste of their own), where I⁻¹ alone would be too small. The
    scores are taken at the full-data estimate `point`, so they are computed
    once and every resample's M is one matrix product (B, participants) @
    (participants, k²); with θ* − θ̂ of order 1/√n this changes the standard
    error by a relative O(1/√n), the order the studentised interval tolerates.
    The fixed item's SE is 0.
    """
    sets, chosen = _choice_sets(counts.events, n_items)
    n_events = counts.events.shape[0]
    free = np.array([i for i in range(n_items) if i != fixed])
    se = np.full(theta.shape, np.nan)
    se[:, fixed] = 0.0
    if not np.isfinite(point).all():
        return se
    per_set = (np.eye(n_items)[chosen] - _probabilities(point[None], sets)[0])[:, free]  # score of each choice
    person = np.asarray(counts.counts @ (per_set[:n_events] + per_set[n_events:]))  # (participants, k)
    k = free.size
    has_trials = (np.asarray(counts.counts.sum(axis=1)).ravel() > 0).astype(np.float64)
    sums = weights @ np.hstack(
        [has_trials[:, None], person, (person[:, :, None] * person[:, None, :]).reshape(-1, k * k)]
    )
    drawn, first, second = sums[:, 0], sums[:, 1 : 1 + k], sums[:, 1 + k :].reshape(-1, k, k)
    with np.errstate(invalid="ignore", divide="ignore"):
        meat = (second - first[:, :, None] * first[:, None, :] / drawn[:, None, None]) * np.where(
            drawn > 1, drawn / (drawn - 1), np.nan
        )[:, None, None]
    ok = np.isfinite(theta).all(axis=1) & np.isfinite(meat).all(axis=(1, 2))
    if not ok.any():
        return se
    set_counts = np.tile(resampled_counts(counts.counts, weights[ok]), 2)
    p = _probabilities(theta[ok], sets)
    info = _information(set_counts, p, _expected(set_counts, p))[:, free][:, :, free]
    invertible = np.abs(np.linalg.det(info)) > 1e-12
    inverse = np.linalg.inv(np.where(invertible[:, None, None], info, np.eye(k)))
    variance = inverse @ meat[ok] @ inverse
    diagonal = np.sqrt(np.maximum(np.diagonal(variance, axis1=1, axis2=2), 0.0))
    se[np.ix_(np.flatnonzero(ok), free)] = np.where(invertible[:, None], diagonal, np.nan)
    return se


def resampled_counts(counts: sparse.csr_matrix, weights: np.ndarray) -> np.ndarray:
    """(B, E) ranking counts of each resample: weights (B, participants) @ counts (participants, E).

    Dense on purpose: E is a few dozen, so the dense copy is small and the product is one BLAS call.
    """
    weighted: np.ndarray = weights @ counts.toarray()
    return weighted


def _probabilities(theta: np.ndarray, sets: np.ndarray) -> np.ndarray:
    """(B, J, n) choice probabilities of every item in every choice set."""
    weight = np.exp(theta - theta.max(axis=1, keepdims=True))[:, None, :] * sets
    p: np.ndarray = weight / weight.sum(axis=2, keepdims=True)
    return p


def _expected(set_counts: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(B, n) expected number of choices of each item."""
    expected: np.ndarray = (set_counts[:, None, :] @ p)[:, 0]
    return expected


def _information(set_counts: np.ndarray, p: np.ndarray, expected: np.ndarray) -> np.ndarray:
    """(B, n, n) Fisher information (= −Hessian of the log-likelihood)."""
    n_items = p.shape[2]
    information: np.ndarray = (
        expected[:, :, None] * np.eye(n_items) - (p * set_counts[:, :, None]).transpose(0, 2, 1) @ p
    )
    return information


def _choice_sets(events: np.ndarray, n_items: int) -> tuple[np.ndarray, np.ndarray]:
    """Each ranking (a, b, c) is a choice of a from {a, b, c}, then of b from {b, c}."""
    full = np.zeros((events.shape[0], n_items))
    rows = np.arange(events.shape[0])
    for k in range(3):
        full[rows, events[:, k]] = 1.0
    pair = full.copy()
    pair[rows, events[:, 0]] = 0.0
    return np.concatenate([full, pair]), np.concatenate([events[:, 0], events[:, 1]])


def _estimable(n_items: int, ordered: np.ndarray) -> bool:
    """The MLE exists iff the 'ranked above' graph is strongly connected (Hunter 2004)."""
    above = np.zeros((n_items, n_items), dtype=bool)
    for hi, lo in ((0, 1), (0, 2), (1, 2)):
        above[ordered[:, hi], ordered[:, lo]] = True
    shown = np.unique(ordered)
    if shown.size < n_items:
        return False
    reach = above | np.eye(n_items, dtype=bool)
    for _ in range(n_items):
        reach = reach | (reach.astype(int) @ reach.astype(int) > 0)
    return bool(reach.all())
