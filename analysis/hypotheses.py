"""The original study's four hypotheses, tested on the included participants.

H1 naturalness goes with the wish to interact; H2 naturalness goes with
energy efficiency; H3 the real-dog strategy is the most natural; H4 the fixed
baseline is the least natural. Each returns a frozen result whose fields are
hypotheses.json's keys (docs/analysis.md), with a verdict of "supported",
"not supported" or "unclear" ("not tested" for H2 without a CoT).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import permutations
from typing import Generic, TypeVar

import numpy as np
import pandas as pd

from analysis import bootstrap
from analysis.rankings import Rankings
from analysis.scores import ALL_GAITS, tally


@dataclass(frozen=True)
class OriginalH1:
    """The original study's would-interact agreement, beside which H1's share is reported."""

    agree: int
    trials: int
    share: float
    participants: int


ORIGINAL_H1 = OriginalH1(agree=862, trials=882, share=862 / 882, participants=49)
CHANCE_AGREEMENT = 1 / 3  # would-interact picked at random among three panels
DECISIVE = 0.95  # bootstrap probability for H3/H4 verdicts


@dataclass(frozen=True)
class H1Result:
    hypothesis: str
    agree: int
    trials: int
    share: float
    ci_low: float
    ci_high: float
    chance: float
    original: OriginalH1
    verdict: str
    test: str


@dataclass(frozen=True)
class MostNatural:
    """H3 in one gait (or all): the real-dog strategy's rank and its bootstrap probability of ranking first."""

    rank: int
    naturalness: float
    p_most_natural: float


@dataclass(frozen=True)
class LeastNatural:
    """H4 in one gait (or all): the baseline's rank of `of` and the probability that it ranks last."""

    rank: int
    of: int
    p_least_natural: float


Extreme = TypeVar("Extreme", MostNatural, LeastNatural)


@dataclass(frozen=True)
class ExtremeResult(Generic[Extreme]):
    """H3 or H4: per gait (and `all`), with the verdict taken over all gaits."""

    hypothesis: str
    per_gait: dict[str, Extreme]
    verdict: str
    test: str
    original: str


@dataclass(frozen=True)
class RankTests:
    """Spearman and Kendall of two short series, with exact permutation p-values."""

    n: int
    spearman_rho: float
    kendall_tau: float
    spearman_p_two_sided: float
    spearman_p_one_sided: float
    kendall_p_two_sided: float
    kendall_p_one_sided: float
    smallest_possible_p_two_sided: float


@dataclass(frozen=True)
class GaitEfficiency(RankTests):
    """H2 in one gait: the rank tests over the strategies whose CoT and naturalness are known."""

    strategies: list[str]
    naturalness: list[float]
    cot: list[float]


@dataclass(frozen=True)
class NotTested:
    """Why a test did not run (a gait, or the pooled H2, without enough points)."""

    note: str


@dataclass(frozen=True)
class PooledUntested:
    verdict: str
    points: int
    note: str


@dataclass(frozen=True)
class PooledEfficiency:
    """The pooled H2 test over the strategy × gait points, centred within each gait."""

    points: int
    gaits: list[str]
    strategies: dict[str, list[str]]
    pearson_r: float
    ci_low: float
    ci_high: float
    p_one_sided: float
    p_two_sided: float
    permutations: int
    exact: bool
    smallest_possible_p_one_sided: float
    verdict: str


@dataclass(frozen=True)
class CotPoint:
    """One (gait, strategy) point H2 had: NaN where no CoT or no score."""

    gait: str
    strategy: str
    cot: float
    naturalness: float


@dataclass(frozen=True)
class H2Result:
    hypothesis: str
    test: str
    cot_source: str
    cot_used: list[CotPoint]
    pooled: PooledEfficiency | PooledUntested
    per_gait: dict[str, GaitEfficiency | NotTested]
    verdict: str
    weakness: str
    original: str


@dataclass(frozen=True)
class H2Untested:
    """H2 without any CoT: neither a sweep nor the filmed runs gave one."""

    hypothesis: str
    test: str
    verdict: str
    note: str


def h1_interaction(r: Rankings, weights: np.ndarray) -> H1Result:
    """Share of trials where most natural == would interact, with a participant-bootstrap CI."""
    n_people = len(r.participants)
    agree = np.bincount(r.participant, weights=(r.most == r.interact).astype(float), minlength=n_people)[:, None]
    trials = np.bincount(r.participant, minlength=n_people).astype(float)[:, None]
    ci = bootstrap.ratio_intervals([(agree, trials)], weights, bounds=[(0.0, 1.0)])[0]
    share, low, high = float(ci.value[0]), ci.low, ci.high
    verdict = "supported" if low[0] > CHANCE_AGREEMENT else "not supported" if high[0] < CHANCE_AGREEMENT else "unclear"
    return H1Result(
        hypothesis="H1: the most natural robot is the one people would most like to interact with",
        agree=int(agree.sum()),
        trials=int(trials.sum()),
        share=share,
        ci_low=float(low[0]),
        ci_high=float(high[0]),
        chance=CHANCE_AGREEMENT,
        original=ORIGINAL_H1,
        verdict=verdict,
        test="supported when the 95% CI lies above chance (1/3)",
    )


def _naturalness_by_gait(r: Rankings, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Point (gaits+1, strategies) and resampled (B, gaits+1, strategies) naturalness; baseline 0."""
    t = tally(r)
    shape = (len(t.grid.gaits) + 1, len(t.grid.strategies))
    point = bootstrap.ratio(t.natural_mean, t.natural_shown, np.ones((1, len(r.participants))))[0].reshape(shape)
    resampled = bootstrap.ratio(t.natural_mean, t.natural_shown, weights).reshape(-1, *shape)
    point[:, 0] = 0.0
    resampled[:, :, 0] = 0.0
    return point, resampled


def h3_h4_extremes(
    r: Rankings, weights: np.ndarray, real_dog: str
) -> tuple[ExtremeResult[MostNatural], ExtremeResult[LeastNatural]]:
    """H3 (real-dog most natural) and H4 (baseline least natural), per gait and overall.

    The verdict uses the bootstrap probability that the strategy is ranked
    first (H3) or the baseline last (H4) overall: supported at >= 0.95, not
    supported at <= 0.05, unclear between.
    """
    point, resampled = _naturalness_by_gait(r, weights)
    dog = r.strategies.index(real_dog)
    names = (*r.gaits, ALL_GAITS)
    valid = ~np.isnan(resampled).any(axis=2)
    top = np.where(valid, np.nanargmax(np.nan_to_num(resampled, nan=-np.inf), axis=2) == dog, False)
    bottom = np.where(valid, (resampled[:, :, 1:] > 0).all(axis=2), False)
    p_top = top.sum(axis=0) / np.maximum(valid.sum(axis=0), 1)
    p_bottom = bottom.sum(axis=0) / np.maximum(valid.sum(axis=0), 1)

    def rank_of(row: np.ndarray, index: int) -> int:
        return int(1 + np.sum(row > row[index]))

    h3 = ExtremeResult(
        hypothesis=f"H3: the real-dog strategy ({real_dog}) is the most natural",
        per_gait={
            g: MostNatural(rank_of(point[i], dog), float(point[i, dog]), float(p_top[i])) for i, g in enumerate(names)
        },
        verdict=_verdict(p_top[-1]),
        test="bootstrap probability of ranking first overall: supported >= 0.95, not supported <= 0.05",
        original="not supported (real-dog scored below the fixed baseline)",
    )
    h4 = ExtremeResult(
        hypothesis=f"H4: the fixed baseline ({r.strategies[0]}) is the least natural",
        per_gait={
            g: LeastNatural(rank_of(point[i], 0), len(r.strategies), float(p_bottom[i])) for i, g in enumerate(names)
        },
        verdict=_verdict(p_bottom[-1]),
        test="bootstrap probability that every strategy scores above the baseline overall: "
        "supported >= 0.95, not supported <= 0.05",
        original="not supported (stiffness and real-dog scored below fixed)",
    )
    return h3, h4


def _verdict(probability: float) -> str:
    return "supported" if probability >= DECISIVE else "not supported" if probability <= 1 - DECISIVE else "unclear"


def exact_rank_tests(x: np.ndarray, y: np.ndarray) -> RankTests:
    """Spearman's rho and Kendall's tau of x vs y, with exact permutation p-values over all n! orders of y."""
    from scipy import stats  # 0.4 s to import: loaded where it is used, so importing the analysis is quick

    n = x.size
    rho = float(stats.spearmanr(x, y).statistic)
    tau = float(stats.kendalltau(x, y).statistic)
    orders = np.array(list(permutations(range(n))))
    shuffled = y[orders]
    rx = stats.rankdata(x)
    ry = stats.rankdata(shuffled, axis=1)
    rx_c = rx - rx.mean()
    ry_c = ry - ry.mean(axis=1, keepdims=True)
    rhos = (ry_c @ rx_c) / np.sqrt((rx_c**2).sum() * (ry_c**2).sum(axis=1))
    i, j = np.triu_indices(n, 1)
    concordance = np.sign(x[j] - x[i])[None, :] * np.sign(shuffled[:, j] - shuffled[:, i])
    ties_x = np.sum(np.sign(x[j] - x[i]) != 0)
    ties_y = np.sum(np.sign(shuffled[:, j] - shuffled[:, i]) != 0, axis=1)
    taus = concordance.sum(axis=1) / np.sqrt(ties_x * ties_y)
    eps = 1e-12
    return RankTests(
        n=n,
        spearman_rho=rho,
        kendall_tau=tau,
        spearman_p_two_sided=float(np.mean(np.abs(rhos) >= abs(rho) - eps)),
        spearman_p_one_sided=float(np.mean(rhos >= rho - eps)),
        kendall_p_two_sided=float(np.mean(np.abs(taus) >= abs(tau) - eps)),
        kendall_p_one_sided=float(np.mean(taus >= tau - eps)),
        smallest_possible_p_two_sided=2 / math.factorial(n),
    )


def h2_efficiency(
    r: Rankings, weights: np.ndarray, cot: pd.DataFrame | None, source: str = ""
) -> H2Result | H2Untested:
    """H2 pooled over the gaits (the verdict) and per gait (descriptive), naturalness against efficiency (−CoT).

    `cot` holds (gait, strategy, cot) at the filmed commands; `source` says where it came from.
    """
    hypothesis = "H2: more natural strategies are more energy-efficient (lower cost of transport)"
    test = (
        "pooled over the gaits: Pearson correlation of naturalness and −CoT over the strategy × gait "
        "points, both centred within each gait, exact permutation p over every within-gait reordering "
        "(one-sided: positive association), bootstrap CI over participants; per gait: Spearman and "
        "Kendall over the strategies and the baseline, exact permutation p"
    )
    if cot is None:
        return H2Untested(
            hypothesis,
            test,
            "not tested",
            "no CoT: neither a sweep (--cot), nor run logs of the stimuli, nor a cot in the table of its "
            "outside clips (clips.csv)",
        )
    point, resampled = _naturalness_by_gait(r, weights)
    costs = np.array([[_cot_of(cot, gait, s) for s in r.strategies] for gait in r.gaits])  # (gaits, strategies)
    per_gait: dict[str, GaitEfficiency | NotTested] = {}
    for g, gait in enumerate(r.gaits):
        known = np.isfinite(costs[g]) & np.isfinite(point[g])
        if known.sum() < 3:
            per_gait[gait] = NotTested(f"CoT known for {int(known.sum())} strategies at the filmed command; need 3")
            continue
        if np.ptp(costs[g][known]) == 0 or np.ptp(point[g][known]) == 0:
            per_gait[gait] = NotTested("naturalness or CoT is the same for every strategy: no rank correlation")
            continue
        per_gait[gait] = GaitEfficiency(
            **vars(exact_rank_tests(point[g][known], -costs[g][known])),
            strategies=[s for s, k in zip(r.strategies, known, strict=True) if k],
            naturalness=point[g][known].tolist(),
            cot=costs[g][known].tolist(),
        )
    pooled = pooled_efficiency(point[:-1, 1:], resampled[:, :-1, 1:], costs[:, 1:], r.gaits, r.strategies[1:])
    n_max = max((v.n for v in per_gait.values() if isinstance(v, GaitEfficiency)), default=0)
    weakness = (
        f"Per gait, with only {n_max} strategies there are {math.factorial(n_max)} possible orders: the smallest "
        f"attainable two-sided p is {2 / math.factorial(n_max):.3f}, and one swapped pair changes Spearman's rho "
        f"by {6 * 2 / (n_max * (n_max**2 - 1)):.2f}. With 4 strategies (the paper's) no ordering can reach "
        "two-sided p < 0.05 (2/24 = 0.083), which is why the verdict rests on the pooled test."
        if n_max
        else ""
    )
    return H2Result(
        hypothesis=hypothesis,
        test=test,
        cot_source=source,
        cot_used=[
            CotPoint(gait, s, float(costs[g, k]), float(point[g, k]))
            for g, gait in enumerate(r.gaits)
            for k, s in enumerate(r.strategies)
        ],
        pooled=pooled,
        per_gait=per_gait,
        verdict=pooled.verdict,
        weakness=weakness,
        original="unclear",
    )


def _cot_of(cot: pd.DataFrame, gait: str, strategy: str) -> float:
    rows = cot[(cot["gait"] == gait) & (cot["strategy"] == strategy)]["cot"]
    return float(rows.iloc[0]) if len(rows) else float("nan")


_EXACT_LIMIT = 200_000  # within-gait reorderings enumerated exactly up to this many; sampled beyond
_SAMPLED = 100_000


def pooled_efficiency(
    natural: np.ndarray,
    resampled: np.ndarray,
    costs: np.ndarray,
    gaits: tuple[str, ...],
    strategies: tuple[str, ...],
    rng: np.random.Generator | None = None,
) -> PooledEfficiency | PooledUntested:
    """Pooled H2 over (gaits, strategies) points: naturalness (G, S), its resamples (B, G, S), CoT (G, S).

    Both are centred within each gait, so a gait that is cheaper or better liked
    as a whole adds nothing; the statistic is the Pearson correlation of the
    centred values. Under the null, within each gait any assignment of the CoTs
    to the strategies is equally likely, so the p-value counts all Π k_g!
    within-gait reorderings (a random 100,000 of them when there are more).
    The CI resamples participants (the naturalness); the CoT is a measurement
    of the filmed runs and stays fixed.
    """
    known = np.isfinite(costs) & np.isfinite(natural)
    groups = [np.flatnonzero(known[g]) for g in range(len(gaits))]
    used = [g for g, members in enumerate(groups) if members.size >= 2]
    points = sum(groups[g].size for g in used)
    if len(used) == 0 or points < 3:
        return PooledUntested(
            "not tested",
            points,
            "CoT and naturalness known for fewer than 3 strategy × gait points in gaits with 2 or more",
        )
    x = np.concatenate([natural[g, groups[g]] - natural[g, groups[g]].mean() for g in used])
    y = np.concatenate([costs[g, groups[g]].mean() - costs[g, groups[g]] for g in used])  # −CoT, centred
    if (x @ x) * (y @ y) == 0:
        return PooledUntested(
            "not tested", points, "naturalness or CoT does not vary within any gait: no correlation to test"
        )
    offsets = np.cumsum([0] + [groups[g].size for g in used])
    orders = _within_group_orders([groups[g].size for g in used], rng or np.random.default_rng(0))
    shuffled = np.concatenate([y[offsets[i] : offsets[i + 1]][o] for i, o in enumerate(orders)], axis=1)
    r = _pearson(x, y)
    null = shuffled @ x / np.sqrt((x @ x) * (y @ y))
    exact = orders[0].shape[0] == math.prod(math.factorial(groups[g].size) for g in used)
    eps = 1e-12
    draws = np.concatenate(
        [resampled[:, g, groups[g]] - resampled[:, g, groups[g]].mean(axis=1, keepdims=True) for g in used], axis=1
    )
    finite = np.isfinite(draws).all(axis=1)
    rs = np.array([_pearson(d, y) for d in draws[finite]])
    low, high = np.nanpercentile(rs, [2.5, 97.5]) if rs.size else (np.nan, np.nan)
    p_one = float(np.mean(null >= r - eps)) if exact else float((1 + np.sum(null >= r - eps)) / (1 + null.size))
    p_two = (
        float(np.mean(np.abs(null) >= abs(r) - eps))
        if exact
        else float((1 + np.sum(np.abs(null) >= abs(r) - eps)) / (1 + null.size))
    )
    verdict = "supported" if p_one < 0.05 and r > 0 else "not supported" if r < 0 and p_two < 0.05 else "unclear"
    return PooledEfficiency(
        points=points,
        gaits=[gaits[g] for g in used],
        strategies={gaits[g]: [strategies[i] for i in groups[g]] for g in used},
        pearson_r=r,
        ci_low=float(low),
        ci_high=float(high),
        p_one_sided=p_one,
        p_two_sided=p_two,
        permutations=int(null.size),
        exact=exact,
        smallest_possible_p_one_sided=1 / null.size if exact else 1 / (1 + null.size),
        verdict=verdict,
    )


def _within_group_orders(sizes: list[int], rng: np.random.Generator) -> list[np.ndarray]:
    """Per group, (M, k) index orders; row m across the groups is one joint within-group reordering."""
    total = math.prod(math.factorial(k) for k in sizes)
    if total <= _EXACT_LIMIT:
        per_group = [np.array(list(permutations(range(k)))) for k in sizes]
        grid = np.array(np.meshgrid(*[np.arange(len(p)) for p in per_group], indexing="ij")).reshape(len(sizes), -1)
        return [p[grid[i]] for i, p in enumerate(per_group)]
    return [np.argsort(rng.random((_SAMPLED, k)), axis=1) for k in sizes]


def _pearson(x: np.ndarray, y: np.ndarray) -> float:
    x, y = x - x.mean(), y - y.mean()
    denominator = np.sqrt((x @ x) * (y @ y))
    return float(x @ y / denominator) if denominator > 0 else float("nan")
