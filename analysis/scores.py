"""Naturalness scores per gait and strategy, with cluster-bootstrap CIs.

Every score is a ratio of participant-level sums over a grid of cells
(gait, strategy), the last gait being "all"; that one shape lets the
bootstrap resample all of them with a single weight matrix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

from analysis import bootstrap, model
from analysis.rankings import Rankings

ALL_GAITS = "all"
SCORE_COLUMNS = ["gait", "strategy", "metric", "value", "ci_low", "ci_high", "n"]


@dataclass(frozen=True)
class Grid:
    """Cells (gait, strategy); gait index len(gaits) is every gait pooled."""

    gaits: tuple[str, ...]
    strategies: tuple[str, ...]  # baseline first

    @property
    def size(self) -> int:
        return (len(self.gaits) + 1) * len(self.strategies)

    def labels(self) -> list[tuple[str, str]]:
        return [(g, s) for g in (*self.gaits, ALL_GAITS) for s in self.strategies]


def participant_sums(r: Rankings, grid: Grid, values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(participants, cells) sums of per-panel `values` (n, 3) where `mask`, per gait and pooled."""
    n_s = len(grid.strategies)
    trial = np.repeat(np.arange(r.n_trials), 3).reshape(-1, 3)[mask]
    strategy = r.panel_strategy[mask]
    weight = values[mask].astype(np.float64)
    person = r.participant[trial]
    out = np.zeros((len(r.participants), grid.size))
    for cell in (r.gait[trial] * n_s + strategy, len(grid.gaits) * n_s + strategy):
        out += np.bincount(person * grid.size + cell, weights=weight,
                           minlength=len(r.participants) * grid.size).reshape(out.shape)
    return out


def baseline_relative(r: Rankings) -> np.ndarray:
    """(n, 3) per panel: +1 if the panel ranks above the baseline, −1 if below, 0 on most == least."""
    rank = r.panel_rank()
    base = rank[np.arange(r.n_trials), r.baseline_panel()][:, None]
    score = np.sign(base - rank)
    score[r.conflict] = 0
    return score


@dataclass(frozen=True)
class Tallies:
    """Participant-level sums behind every score; the bootstrap's only input."""

    grid: Grid
    natural_mean: np.ndarray  # participant's mean baseline-relative score (0 where not shown)
    natural_shown: np.ndarray  # 1 where the participant saw the strategy (with the baseline)
    most: np.ndarray
    least: np.ndarray
    appearances: np.ndarray


def tally(r: Rankings) -> Tallies:
    grid = Grid(r.gaits, r.strategies)
    everywhere = np.ones((r.n_trials, 3), dtype=bool)
    non_baseline = r.panel_strategy != 0
    sums = participant_sums(r, grid, baseline_relative(r), non_baseline)
    shown = participant_sums(r, grid, np.ones((r.n_trials, 3)), non_baseline)
    panel = np.arange(3)[None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(shown > 0, sums / np.where(shown > 0, shown, 1), 0.0)
    return Tallies(
        grid=grid,
        natural_mean=mean,
        natural_shown=(shown > 0).astype(np.float64),
        most=participant_sums(r, grid, panel == r.most[:, None], everywhere),
        least=participant_sums(r, grid, panel == r.least[:, None], everywhere),
        appearances=participant_sums(r, grid, np.ones((r.n_trials, 3)), everywhere),
    )


def score_table(r: Rankings, weights: np.ndarray) -> pd.DataFrame:
    """All scores in scores.csv's tidy layout; `weights` are the bootstrap resamples (B, participants)."""
    t = tally(r)
    full = np.ones((1, len(r.participants)))
    baseline_cells = np.array([s == 0 for _ in (*t.grid.gaits, ALL_GAITS) for s in range(len(t.grid.strategies))])
    halve = np.where(baseline_cells, 0.5, 1.0)
    statistics = {
        "naturalness": (t.natural_mean, t.natural_shown, t.natural_shown.sum(axis=0)),
        "best_worst": (t.most - t.least, t.appearances, t.appearances.sum(axis=0)),
        "most_votes": (t.most * halve, None, t.appearances.sum(axis=0)),
        "least_votes": (t.least * halve, None, t.appearances.sum(axis=0)),
    }
    pairs = [(numerator, denominator) for numerator, denominator, _ in statistics.values()]
    values = bootstrap.ratios(pairs, full)
    resampled = bootstrap.ratios(pairs, weights)
    frames = []
    for metric, value, draws in zip(statistics, values, resampled):
        low, high = bootstrap.percentile_ci(draws)
        keep = ~baseline_cells if metric == "naturalness" else np.ones_like(baseline_cells)
        frames.append(_rows(t.grid, metric, value[0], low, high, statistics[metric][2], keep))
    frames.append(_sign_tests(t))
    frames.append(plackett_luce_table(r, weights))
    return pd.concat(frames, ignore_index=True)[SCORE_COLUMNS]


def _rows(grid: Grid, metric: str, value: np.ndarray, low: np.ndarray, high: np.ndarray,
          n: np.ndarray, keep: np.ndarray) -> pd.DataFrame:
    labels = grid.labels()
    return pd.DataFrame({
        "gait": [labels[i][0] for i in np.flatnonzero(keep)],
        "strategy": [labels[i][1] for i in np.flatnonzero(keep)],
        "metric": metric,
        "value": value[keep],
        "ci_low": low[keep],
        "ci_high": high[keep],
        "n": n[keep].astype(int),
    })


def _sign_tests(t: Tallies) -> pd.DataFrame:
    """Two-sided sign test per cell: do more participants prefer s to the baseline than the reverse?"""
    shown = t.natural_shown > 0
    positive = ((t.natural_mean > 0) & shown).sum(axis=0)
    negative = ((t.natural_mean < 0) & shown).sum(axis=0)
    p = np.array([
        stats.binomtest(int(k), int(k + m), 0.5).pvalue if k + m else np.nan for k, m in zip(positive, negative)
    ])
    keep = np.array([s != 0 for _ in (*t.grid.gaits, ALL_GAITS) for s in range(len(t.grid.strategies))])
    nan = np.full(p.size, np.nan)
    return _rows(t.grid, "sign_test_p", p, nan, nan, positive + negative, keep)


def plackett_luce_table(r: Rankings, weights: np.ndarray) -> pd.DataFrame:
    """Plackett-Luce utilities per gait, baseline 0, from trials that rank (most != least)."""
    ranked = ~r.conflict
    ordered = r.ordered_strategies()
    n_items = len(r.strategies)
    rows = []
    for g, gait in enumerate(r.gaits):
        keep = ranked & (r.gait == g)
        counts = model.tally(r.participant[keep], ordered[keep], len(r.participants), n_items)
        start = model.fit_resamples(n_items, counts.events, counts.counts.sum(axis=0, keepdims=True), fixed=0)[0]
        theta = model.fit(n_items, ordered[keep], fixed=0, start=start)
        resampled = model.fit_resamples(n_items, counts.events, weights @ counts.counts, fixed=0, start=theta)
        low, high = bootstrap.percentile_ci(resampled)
        rows.append(pd.DataFrame({
            "gait": gait, "strategy": list(r.strategies), "metric": "pl_utility",
            "value": theta, "ci_low": low, "ci_high": high, "n": int(keep.sum()),
        }))
    return pd.concat(rows, ignore_index=True)
