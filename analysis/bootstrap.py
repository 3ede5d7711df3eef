"""Cluster bootstrap over participants, vectorised as weight matrices.

A participant's trials are not independent (one person's taste runs through
all of them), so the resampling unit is the participant, never a single vote.
A resample is a vector of how often each participant was drawn; every
statistic here is a ratio of participant-level sums, so all resamples are one
matrix product: (B, participants) @ (participants, cells).
"""

from __future__ import annotations

import numpy as np

CI_LEVEL = 0.95


def resample_weights(n_participants: int, n_resamples: int, rng: np.random.Generator) -> np.ndarray:
    """(B, n) draw counts of each participant in each resample; rows sum to n."""
    draws = rng.integers(0, n_participants, size=(n_resamples, n_participants))
    offsets = (np.arange(n_resamples) * n_participants)[:, None]
    counts = np.bincount((draws + offsets).ravel(), minlength=n_resamples * n_participants)
    return counts.reshape(n_resamples, n_participants).astype(np.float64)


def ratio(numerator: np.ndarray, denominator: np.ndarray | None, weights: np.ndarray) -> np.ndarray:
    """Σ_p w_p a_p / Σ_p w_p b_p per cell, for each weight row: (B, n) x (n, K) -> (B, K).

    Without a denominator it is the weighted sum (a count). Cells with no
    weight in the denominator are NaN.
    """
    return ratios([(numerator, denominator)], weights)[0]


def ratios(pairs: list[tuple[np.ndarray, np.ndarray | None]], weights: np.ndarray) -> list[np.ndarray]:
    """`ratio` for several statistics with one pass over the (large) weight matrix."""
    blocks = [block for pair in pairs for block in pair if block is not None]
    sums = weights @ np.hstack(blocks)
    out, start = [], 0
    for numerator, denominator in pairs:
        top = sums[:, start:start + numerator.shape[1]]
        start += numerator.shape[1]
        if denominator is None:
            out.append(top)
            continue
        bottom = sums[:, start:start + denominator.shape[1]]
        start += denominator.shape[1]
        with np.errstate(invalid="ignore", divide="ignore"):
            out.append(np.where(bottom > 0, top / np.where(bottom > 0, bottom, 1.0), np.nan))
    return out


def percentile_ci(resampled: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Percentile interval per column of (B, K) resampled statistics, ignoring failed (NaN) resamples."""
    tail = 100 * (1 - CI_LEVEL) / 2
    low = np.full(resampled.shape[1], np.nan)
    high = low.copy()
    ok = ~np.isnan(resampled).all(axis=0)
    if ok.any():
        low[ok], high[ok] = np.nanpercentile(resampled[:, ok], [tail, 100 - tail], axis=0)
    return low, high
