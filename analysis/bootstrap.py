"""Cluster bootstrap over participants, vectorised as weight matrices, with studentised intervals.

A participant's trials are not independent (one person's taste runs through
all of them), so the resampling unit is the participant, never a single vote.
A resample is a vector of how often each participant was drawn; every
ratio statistic here is a ratio of participant-level sums, so all resamples
are one matrix product: (B, participants) @ (participants, cells).

The intervals are **studentised** (bootstrap-t, Efron & Tibshirani 1993,
ch. 12): each resample's statistic is divided by its own cluster-robust
standard error, and the quantiles of that pivot scale the point estimate's
standard error. Percentile intervals of a mean are too narrow by about the
factor a Student t quantile corrects (coverage 94.4-94.7 % at 120
participants, lower for smaller studies); the pivot carries that correction
and the skewness of bounded scores, at the cost of one more matrix product
for the standard errors (docs/analysis.md, "Uncertainty").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

CI_LEVEL = 0.95
METHOD = (
    "Intervals from a studentised cluster bootstrap (bootstrap-t): each resample draws participants with "
    "replacement, never single votes, and its statistic is divided by its own cluster-robust standard error; "
    "the quantiles of that ratio scale the estimate's standard error. A score every participant shares gets "
    "the resamples' degenerate interval, a single participant's the resamples' percentiles."
)  # the report's words for these intervals (analysis/method.py)
_DRAW_BLOCK = 256  # resamples drawn at once


@dataclass(frozen=True)
class Intervals:
    """Per cell: the point estimate, its cluster-robust standard error and the 95 % interval."""

    value: np.ndarray
    se: np.ndarray
    low: np.ndarray
    high: np.ndarray
    resampled: np.ndarray  # (B, K) the statistic in every resample


def resample_weights(n_participants: int, n_resamples: int, rng: np.random.Generator) -> np.ndarray:
    """(B, n) draw counts of each participant in each resample; rows sum to n.

    Counted row by row: a bincount over one resample's n draws stays in cache,
    where one over all B·n draws at once runs ten times slower.
    """
    weights = np.empty((n_resamples, n_participants))
    for start in range(0, n_resamples, _DRAW_BLOCK):
        draws = rng.integers(0, n_participants, size=(min(_DRAW_BLOCK, n_resamples - start), n_participants))
        for i, row in enumerate(draws):
            weights[start + i] = np.bincount(row, minlength=n_participants)
    return weights


def ratio(numerator: np.ndarray, denominator: np.ndarray | None, weights: np.ndarray) -> np.ndarray:
    """Σ_p w_p a_p / Σ_p w_p b_p per cell, for each weight row: (B, n) x (n, K) -> (B, K).

    Without a denominator it is the weighted sum (a count). Cells with no
    weight in the denominator are NaN.
    """
    sums: np.ndarray = weights @ np.hstack([numerator] if denominator is None else [numerator, denominator])
    if denominator is None:
        return sums
    k = numerator.shape[1]
    return _divide(sums[:, :k], sums[:, k:])


def ratio_intervals(
    pairs: Sequence[tuple[np.ndarray, np.ndarray | None]],
    weights: np.ndarray,
    bounds: list[tuple[float, float]] | None = None,
) -> list[Intervals]:
    """Studentised intervals of ratio statistics Σ a / Σ b (a sum where b is None), one pass over `weights`.

    The cluster-robust (linearised) variance of a ratio R = Σ a / Σ b over m
    participants with b > 0 is m/(m−1) Σ (a − R b)² / (Σ b)²; in a resample the
    sums are weighted, so Σ w a², Σ w a b, Σ w b² and Σ w [b > 0] come from the
    same matrix product as the statistic itself. A sum is n times the ratio with
    b = 1. `bounds` clip each statistic's interval to its range (e.g. [−1, 1]).

    Shapes: weights (..., B, n) and each a, b (..., n, K), the leading axes
    (e.g. many simulated studies at once) shared; results (..., K) and (..., B, K).
    """
    n = weights.shape[-1]
    blocks: list[np.ndarray] = []
    for a, b in pairs:
        b = np.ones_like(a) if b is None else b
        blocks += [a, b, a * a, a * b, b * b, (b > 0).astype(np.float64)]
    columns = np.concatenate(blocks, axis=-1)
    full = columns.sum(axis=-2, keepdims=True)
    resampled = weights @ columns
    out, start = [], 0
    for i, (a, b) in enumerate(pairs):
        k = a.shape[-1]
        parts = [
            (full[..., start + j * k : start + (j + 1) * k], resampled[..., start + j * k : start + (j + 1) * k])
            for j in range(6)
        ]
        start += 6 * k
        (value, value_se), (draws, draws_se) = (_ratio_and_se(*(p[which] for p in parts)) for which in (0, 1))
        scale = n if b is None else 1.0
        value, value_se = value[..., 0, :], value_se[..., 0, :]
        low, high = studentised_ci(value, value_se, draws, draws_se, None if bounds is None else bounds[i])
        out.append(Intervals(scale * value, scale * value_se, scale * low, scale * high, scale * draws))
    return out


def _ratio_and_se(
    sa: np.ndarray, sb: np.ndarray, saa: np.ndarray, sab: np.ndarray, sbb: np.ndarray, m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    value = _divide(sa, sb)
    r = np.nan_to_num(value)
    residual = np.maximum(saa - 2 * r * sab + r * r * sbb, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        se = np.sqrt(residual * np.where(m > 1, m / (m - 1), np.nan)) / sb
    return value, np.where(sb > 0, se, np.nan)


def studentised_ci(
    value: np.ndarray,
    se: np.ndarray,
    resampled: np.ndarray,
    resampled_se: np.ndarray,
    bounds: tuple[float, float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Bootstrap-t interval per cell: [θ − q₉₇.₅ se, θ − q₂.₅ se], q the quantiles of (θ* − θ) / se*.

    value, se (..., K); resampled, resampled_se (..., B, K). A resample whose
    standard error is 0 (every drawn participant scored alike) has an infinite
    pivot unless it reproduces θ (then 0); failed resamples (NaN) are ignored. A
    point estimate with se = 0 (every participant scored alike) gets the degenerate
    interval [θ, θ], which is also every resample's value. Where the pivot is
    undefined but the resamples are not (a single participant: no standard error),
    the interval is their 2.5-97.5 % percentiles, still one from the bootstrap. A
    scale's `bounds` clip the interval to its range.
    """
    tail = (1 - CI_LEVEL) / 2
    diff = resampled - value[..., None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        pivot = np.where(resampled_se > 0, diff / resampled_se, np.where(diff == 0, 0.0, np.sign(diff) * np.inf))
    pivot[np.isnan(resampled) | np.isnan(resampled_se)] = np.nan
    ok = np.isfinite(value) & np.isfinite(se) & (np.isfinite(pivot).sum(axis=-2) > 1)
    pivot = np.where(ok[..., None, :], pivot, 0.0)  # cells without an interval: no all-NaN quantile
    q_low, q_high = np.nanquantile(pivot, [tail, 1 - tail], axis=-2, method="inverted_cdf")
    with np.errstate(invalid="ignore"):
        low = np.where(ok, np.where(se > 0, value - q_high * se, value), np.nan)
        high = np.where(ok, np.where(se > 0, value - q_low * se, value), np.nan)
    percentile = np.isfinite(value) & ~ok & (np.isfinite(resampled).sum(axis=-2) > 1)
    if percentile.any():
        drawn = np.where(percentile[..., None, :], resampled, 0.0)
        p_low, p_high = np.nanquantile(drawn, [tail, 1 - tail], axis=-2, method="inverted_cdf")
        low, high = np.where(percentile, p_low, low), np.where(percentile, p_high, high)
    if bounds is not None:
        low, high = np.clip(low, *bounds), np.clip(high, *bounds)
    return low, high


def _divide(top: np.ndarray, bottom: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(bottom > 0, top / np.where(bottom > 0, bottom, 1.0), np.nan)
