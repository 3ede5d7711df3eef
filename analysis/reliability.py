"""Split-half reliability of the naturalness ranking."""

from __future__ import annotations

import numpy as np

from analysis import bootstrap
from analysis.rankings import Rankings
from analysis.scores import ALL_GAITS, tally


def split_half_reliability(r: Rankings, n_splits: int, rng: np.random.Generator) -> dict[str, float]:
    """Mean Spearman correlation of the naturalness ranking between random participant halves.

    Per gait over its strategies (the baseline at 0 included) and pooled over
    every (gait, strategy) cell, with the Spearman-Brown step-up to full length.
    """
    t = tally(r)
    n_people = len(r.participants)
    if n_people < 4:
        return {}
    halves = np.argsort(rng.random((n_splits, n_people)), axis=1) < n_people // 2
    a = bootstrap.ratio(t.natural_mean, t.natural_shown, halves.astype(np.float64))
    b = bootstrap.ratio(t.natural_mean, t.natural_shown, (~halves).astype(np.float64))
    n_s = len(t.grid.strategies)
    result: dict[str, float] = {}
    groups = {gait: slice(g * n_s, (g + 1) * n_s) for g, gait in enumerate(t.grid.gaits)}
    groups[ALL_GAITS] = slice(0, len(t.grid.gaits) * n_s)
    for name, cells in groups.items():
        rho = _rowwise_spearman(np.nan_to_num(a[:, cells]), np.nan_to_num(b[:, cells]))
        mean = float(np.nanmean(rho)) if np.isfinite(rho).any() else float("nan")
        result[name] = mean
        result[f"{name}_spearman_brown"] = 2 * mean / (1 + mean) if np.isfinite(mean) and mean > -1 else float("nan")
    return result


def _rowwise_spearman(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    from scipy import stats  # 0.4 s to import: loaded where it is used, so importing the analysis is quick

    ra = stats.rankdata(a, axis=1)
    rb = stats.rankdata(b, axis=1)
    ra -= ra.mean(axis=1, keepdims=True)
    rb -= rb.mean(axis=1, keepdims=True)
    denominator = np.sqrt((ra**2).sum(axis=1) * (rb**2).sum(axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(denominator > 0, (ra * rb).sum(axis=1) / np.where(denominator > 0, denominator, 1), np.nan)
