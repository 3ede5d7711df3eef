"""Naturalness scores per gait and strategy, with cluster-bootstrap CIs.

Every score is a ratio of participant-level sums over a grid of cells
(gait, strategy), the last gait being "all"; that one shape lets the
bootstrap resample all of them with a single weight matrix.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis import bootstrap, plackett_luce
from analysis.rankings import Rankings

ALL_GAITS = "all"
SCORE_COLUMNS = ["gait", "strategy", "metric", "value", "ci_low", "ci_high", "n", "note"]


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
        out += np.bincount(
            person * grid.size + cell, weights=weight, minlength=len(r.participants) * grid.size
        ).reshape(out.shape)
    return out


def baseline_relative(r: Rankings) -> np.ndarray:
    """(n, 3) per panel: +1 if the panel ranks above the baseline, −1 if below, 0 on most == least."""
    rank = r.panel_rank()
    base = rank[np.arange(r.n_trials), r.baseline_panel()][:, None]
    score: np.ndarray = np.sign(base - rank)
    score[r.conflict] = 0
    return score


def paper_relative(r: Rankings) -> np.ndarray:
    """(n, 3) per panel, the paper's scale: ((most − least) − (most_b − least_b)) / 2, half the rank difference.

    A panel's most − least is +1 on top, 0 in the middle, −1 at the bottom, and
    0 for every panel of a most == least trial, so that trial scores 0 too.
    """
    panel = np.arange(3)[None, :]
    votes = (panel == r.most[:, None]).astype(np.float64) - (panel == r.least[:, None])
    relative: np.ndarray = (votes - votes[np.arange(r.n_trials), r.baseline_panel()][:, None]) / 2
    return relative


@dataclass(frozen=True)
class Tallies:
    """Participant-level sums behind every score; the bootstrap's only input."""

    grid: Grid
    natural_mean: np.ndarray  # participant's mean baseline-relative score (0 where not shown)
    paper_mean: np.ndarray  # the same on the paper's half-rank-difference scale
    natural_shown: np.ndarray  # 1 where the participant saw the strategy (with the baseline)
    most: np.ndarray
    least: np.ndarray
    appearances: np.ndarray


@functools.lru_cache(maxsize=2)
def tally(r: Rankings) -> Tallies:
    """The participant sums of one Rankings, computed once however many scores and tests need them."""
    grid = Grid(r.gaits, r.strategies)
    everywhere = np.ones((r.n_trials, 3), dtype=bool)
    panel = np.arange(3)[None, :]
    natural, shown = participant_means(r, baseline_relative(r))
    return Tallies(
        grid=grid,
        natural_mean=natural,
        paper_mean=participant_means(r, paper_relative(r))[0],
        natural_shown=shown,
        most=participant_sums(r, grid, panel == r.most[:, None], everywhere),
        least=participant_sums(r, grid, panel == r.least[:, None], everywhere),
        appearances=participant_sums(r, grid, np.ones((r.n_trials, 3)), everywhere),
    )


def participant_means(r: Rankings, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(participants, cells): each participant's mean of a baseline-relative score `values` (n, 3) over
    their trials showing the strategy, 0 where they never saw it; and 1 where they did."""
    grid = Grid(r.gaits, r.strategies)
    non_baseline = r.panel_strategy != 0
    shown = participant_sums(r, grid, np.ones((r.n_trials, 3)), non_baseline)
    sums = participant_sums(r, grid, values, non_baseline)
    return np.where(shown > 0, sums / np.where(shown > 0, shown, 1), 0.0), (shown > 0).astype(np.float64)


def baseline_cells(grid: Grid) -> np.ndarray:
    return np.array([s == 0 for _ in (*grid.gaits, ALL_GAITS) for s in range(len(grid.strategies))])


def score_table(r: Rankings, weights: np.ndarray) -> pd.DataFrame:
    """All scores in scores.csv's tidy layout; `weights` are the bootstrap resamples (B, participants)."""
    frames = [ratio_scores(r, weights), _sign_tests(tally(r)), plackett_luce_table(r, weights)]
    return pd.concat(frames, ignore_index=True)[SCORE_COLUMNS]


def ratio_scores(r: Rankings, weights: np.ndarray) -> pd.DataFrame:
    """The scores that are ratios of participant sums (naturalness on both scales, best–worst, votes)."""
    t = tally(r)
    base = baseline_cells(t.grid)
    halve = np.where(base, 0.5, 1.0)
    unit, counts = (-1.0, 1.0), (0.0, np.inf)
    statistics = {  # metric: (numerator, denominator, n, range, rows kept)
        "naturalness": (t.natural_mean, t.natural_shown, t.natural_shown.sum(axis=0), unit, ~base),
        "naturalness_paper": (t.paper_mean, t.natural_shown, t.natural_shown.sum(axis=0), unit, ~base),
        "best_worst": (t.most - t.least, t.appearances, t.appearances.sum(axis=0), unit, None),
        "most_votes": (t.most * halve, None, t.appearances.sum(axis=0), counts, None),
        "least_votes": (t.least * halve, None, t.appearances.sum(axis=0), counts, None),
    }
    intervals = bootstrap.ratio_intervals(
        [(a, b) for a, b, *_ in statistics.values()], weights, bounds=[bounds for *_, bounds, _ in statistics.values()]
    )
    return pd.concat(
        [
            _rows(t.grid, metric, ci, n, np.ones_like(base) if keep is None else keep)
            for (metric, (_, _, n, _, keep)), ci in zip(statistics.items(), intervals, strict=True)
        ],
        ignore_index=True,
    )


def _rows(grid: Grid, metric: str, ci: bootstrap.Intervals, n: np.ndarray, keep: np.ndarray) -> pd.DataFrame:
    labels = grid.labels()
    why = "a p-value, without an interval" if metric == "sign_test_p" else "no interval: no resample could be scored"
    notes = np.where(
        n == 0, "not estimable: no participant saw it beside the baseline", np.where(np.isnan(ci.low), why, "")
    )
    return pd.DataFrame(
        {
            "gait": [labels[i][0] for i in np.flatnonzero(keep)],
            "strategy": [labels[i][1] for i in np.flatnonzero(keep)],
            "metric": metric,
            "value": ci.value[keep],
            "ci_low": ci.low[keep],
            "ci_high": ci.high[keep],
            "n": n[keep].astype(int),
            "note": notes[keep],
        }
    )


def _sign_tests(t: Tallies) -> pd.DataFrame:
    """Two-sided sign test per cell: do more participants prefer s to the baseline than the reverse?"""
    from scipy import stats  # 0.4 s to import: loaded where it is used, so importing the analysis is quick

    shown = t.natural_shown > 0
    positive = ((t.natural_mean > 0) & shown).sum(axis=0)
    negative = ((t.natural_mean < 0) & shown).sum(axis=0)
    p = np.array(
        [
            stats.binomtest(int(k), int(k + m), 0.5).pvalue if k + m else np.nan
            for k, m in zip(positive, negative, strict=True)
        ]
    )
    nan = np.full(p.size, np.nan)
    return _rows(
        t.grid,
        "sign_test_p",
        bootstrap.Intervals(p, nan, nan, nan, nan[None]),
        positive + negative,
        ~baseline_cells(t.grid),
    )


def plackett_luce_table(r: Rankings, weights: np.ndarray) -> pd.DataFrame:
    """Plackett-Luce utilities per gait and pooled over every gait, baseline 0, from the ranked trials.

    A strategy ranked first (or last) in every trial of a gait that shows it has
    no finite maximum-likelihood utility, and makes the whole gait's fit diverge.
    It is reported as not estimable, with why, and the others are fitted to the
    trials that do not show it: under Plackett–Luce a subset of the rankings
    identifies the same utilities. The baseline is 0 whatever the data.
    """
    ranked = ~r.conflict
    rows = []
    for g, gait in [*enumerate(r.gaits), (None, ALL_GAITS)]:
        keep = ranked if g is None else ranked & (r.gait == g)
        value, low, high, notes = _plackett_luce_cells(
            r, keep, weights, "every trial" if g is None else f"every {gait} trial"
        )
        rows.append(
            pd.DataFrame(
                {
                    "gait": gait,
                    "strategy": list(r.strategies),
                    "metric": "pl_utility",
                    "value": value,
                    "ci_low": low,
                    "ci_high": high,
                    "n": int(keep.sum()),
                    "note": notes,
                }
            )
        )
    return pd.concat(rows, ignore_index=True)


def _plackett_luce_cells(
    r: Rankings, keep: np.ndarray, weights: np.ndarray, trials: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """One gait's utilities, intervals and notes, setting aside strategies that always won or always lost."""
    n_items = len(r.strategies)
    value, low, high = (np.full(n_items, np.nan) for _ in range(3))
    notes = [""] * n_items
    items = np.arange(n_items)  # the strategies still fitted; the baseline, 0, stays first
    every = r.ordered_strategies(keep)
    while True:
        ordered = r.ordered_strategies(keep)
        items = np.intersect1d(items, np.union1d([0], ordered))  # a strategy no kept trial shows has no utility
        if items.size < 2:  # nothing beside the baseline to fit
            break
        local = np.searchsorted(items, ordered)  # the kept trials show only kept strategies
        ci = plackett_luce_intervals(items.size, r.participant[keep], local, len(r.participants), weights, fixed=0)
        fitted = items[np.isfinite(ci.value)]
        value[fitted], low[fitted], high[fitted] = (x[np.isfinite(ci.value)] for x in (ci.value, ci.low, ci.high))
        if fitted.size == items.size:
            break
        extreme = _always_first_or_last(ordered, n_items)
        if not extreme or 0 in extreme:
            break
        for item, place in extreme.items():
            notes[item] = f"not estimable: {trials} showing {r.strategies[item]} ranked it {place}"
        keep = keep & ~np.isin(r.panel_strategy, list(extreme)).any(axis=1)
        items = items[~np.isin(items, list(extreme))]
    for item in np.flatnonzero(np.isnan(value)).tolist():
        notes[item] = notes[item] or _unestimable(r, every, item, trials)
    value[0] = low[0] = high[0] = 0.0
    notes[0] = "the baseline, 0 by definition"
    return value, low, high, notes


def _always_first_or_last(ordered: np.ndarray, n_items: int) -> dict[int, str]:
    """Strategies shown in these rankings that every one of them put first, or every one put last."""
    out = {}
    for item in np.unique(ordered):
        shows = (ordered == item).any(axis=1)
        if (ordered[shows, 0] == item).all():
            out[int(item)] = "first"
        elif (ordered[shows, 2] == item).all():
            out[int(item)] = "last"
    return out


def _unestimable(r: Rankings, ordered: np.ndarray, item: int, trials: str) -> str:
    if not (ordered == item).any():
        return f"not estimable: no ranked trial showing {r.strategies[item]}"
    first = _always_first_or_last(ordered, len(r.strategies)).get(0)
    if first:
        return f"not estimable: {trials} showing the baseline ranked it {first}, so nothing is measured against it"
    return "not estimable: the ranked trials do not connect every strategy to the baseline"


def plackett_luce_intervals(
    n_items: int, participant: np.ndarray, ordered: np.ndarray, n_participants: int, weights: np.ndarray, fixed: int
) -> bootstrap.Intervals:
    """Plackett-Luce utilities of rankings `ordered` (k, 3), item `fixed` at 0, with studentised intervals.

    The point estimate and every resample are maximum-likelihood fits of the
    ranking counts (analysis.plackett_luce), each with its cluster-robust standard error.
    """
    counts = plackett_luce.tally(participant, ordered, n_participants, n_items)
    theta = plackett_luce.fit(n_items, counts, fixed=fixed)
    resampled = plackett_luce.fit_resamples(
        n_items, counts.events, plackett_luce.resampled_counts(counts.counts, weights), fixed=fixed, start=theta
    )
    se = plackett_luce.robust_se(n_items, counts, np.ones((1, n_participants)), theta[None], theta, fixed)[0]
    resampled_se = plackett_luce.robust_se(n_items, counts, weights, resampled, theta, fixed)
    low, high = bootstrap.studentised_ci(theta, se, resampled, resampled_se)
    low[fixed] = high[fixed] = 0.0 if np.isfinite(theta[fixed]) else np.nan
    return bootstrap.Intervals(theta, se, low, high, resampled)
