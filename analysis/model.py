"""Plackett-Luce utilities, with one item fixed at 0 (the baseline, or the middle panel).

A trial ranked top > middle > bottom has likelihood
    exp(θ_top) / Σ_{top,mid,bot} exp(θ) · exp(θ_mid) / Σ_{mid,bot} exp(θ)
(Plackett 1975; Luce 1959). The strategies' point estimate is choix's I-LSR
(Maystre & Grossglauser 2015). The bootstrap refits the same likelihood
thousands of times, which choix cannot do fast (it takes one tuple per
trial and has no weighted data), so resamples are fitted here by batched
Newton steps on the counts of each distinct ranking: a design has few of
them (60 for 5 strategies), so one resample costs a few (B, 120, 5, 5) array
operations, whatever the number of participants. The same solver on the
full counts warm-starts choix, so its I-LSR needs a pass or two over the
trials instead of several (choix's default tolerance, 1e-8). Tests check the two agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import choix
import numpy as np
from scipy import sparse

_MAX_NEWTON_STEPS = 60
_MAX_STEP = 2.0  # per Newton step, in utility units: keeps early steps from overshooting
_SE_CHUNK = 100  # resamples per block of the sandwich: (participants, 100, items) floats at a time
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


def fit(n_items: int, ordered: np.ndarray, fixed: int, start: np.ndarray | None = None) -> np.ndarray:
    """Maximum-likelihood utilities of all rankings `ordered` (n, 3), θ[fixed] = 0; NaN if none exists.

    `start` warm-starts choix's iterations (each one a pass over every trial).
    """
    if ordered.shape[0] == 0 or not _estimable(n_items, ordered):
        return np.full(n_items, np.nan)
    initial = start if start is not None and np.isfinite(start).all() else None
    try:
        theta = choix.ilsr_rankings(n_items, list(map(tuple, ordered.tolist())), initial_params=initial)
    except RuntimeError:  # choix's I-LSR did not converge
        return np.full(n_items, np.nan)
    return theta - theta[fixed]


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
    n_items: int, events: np.ndarray, counts: sparse.csr_matrix, weights: np.ndarray, theta: np.ndarray, fixed: int
) -> np.ndarray:
    """(B, n_items) cluster-robust (sandwich) standard errors of `theta` (B, n_items), participants as clusters.

    `counts` (participants, E) are each participant's ranking counts and
    `weights` (B, participants) how often each was drawn. The variance is
    I⁻¹ M I⁻¹ with I the Fisher information and M = m/(m−1) Σ_p w_p s_p s_pᵀ over
    the participants' score vectors s_p at θ, m the participants drawn: it stays
    right when one participant's trials are correlated (a taste of their own),
    where the model's I⁻¹ alone would be too small. The fixed item's SE is 0.
    """
    sets, chosen = _choice_sets(events, n_items)
    n_events = events.shape[0]
    outcome = np.eye(n_items)[chosen]
    free = np.array([i for i in range(n_items) if i != fixed])
    se = np.full(theta.shape, np.nan)
    se[:, fixed] = 0.0
    for chunk in np.array_split(np.arange(theta.shape[0]), max(1, theta.shape[0] // _SE_CHUNK)):
        ok = chunk[np.isfinite(theta[chunk]).all(axis=1)]
        if ok.size == 0:
            continue
        p = _probabilities(theta[ok], sets)  # (b, J, n)
        set_counts = np.tile(resampled_counts(counts, weights[ok]), 2)  # (b, J)
        info = _information(set_counts, p, _expected(set_counts, p))[:, free][:, :, free]
        per_set = (outcome[None] - p)[:, :, free]  # score of each choice set
        per_event = per_set[:, :n_events] + per_set[:, n_events:]  # (b, E, f)
        flat = per_event.transpose(1, 0, 2).reshape(n_events, -1)
        person = np.asarray(counts @ flat).reshape(counts.shape[0], ok.size, free.size)  # (participants, b, f)
        weighted = person * weights[ok].T[:, :, None]
        meat = weighted.transpose(1, 2, 0) @ person.transpose(1, 0, 2)  # Σ_p w_p s_p s_pᵀ per resample
        drawn = weights[ok] @ (np.asarray(counts.sum(axis=1)).ravel() > 0)  # participants drawn, with repeats
        with np.errstate(invalid="ignore", divide="ignore"):
            meat *= np.where(drawn > 1, drawn / (drawn - 1), np.nan)[:, None, None]
        try:
            inverse = np.linalg.inv(info)
        except np.linalg.LinAlgError:
            continue
        variance = inverse @ meat @ inverse
        se[np.ix_(ok, free)] = np.sqrt(np.maximum(np.diagonal(variance, axis1=1, axis2=2), 0.0))
    return se


def resampled_counts(counts: sparse.csr_matrix, weights: np.ndarray) -> np.ndarray:
    """(B, E) ranking counts of each resample: weights (B, participants) @ counts (participants, E)."""
    return np.asarray(counts.T @ weights.T).T


def _probabilities(theta: np.ndarray, sets: np.ndarray) -> np.ndarray:
    """(B, J, n) choice probabilities of every item in every choice set."""
    weight = np.exp(theta - theta.max(axis=1, keepdims=True))[:, None, :] * sets
    return weight / weight.sum(axis=2, keepdims=True)


def _expected(set_counts: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(B, n) expected number of choices of each item."""
    return (set_counts[:, None, :] @ p)[:, 0]


def _information(set_counts: np.ndarray, p: np.ndarray, expected: np.ndarray) -> np.ndarray:
    """(B, n, n) Fisher information (= −Hessian of the log-likelihood)."""
    n_items = p.shape[2]
    return expected[:, :, None] * np.eye(n_items) - (p * set_counts[:, :, None]).transpose(0, 2, 1) @ p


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
