"""The original study's four hypotheses, tested on the included participants.

H1 naturalness goes with the wish to interact; H2 naturalness goes with
energy efficiency; H3 the real-dog strategy is the most natural; H4 the fixed
baseline is the least natural. Each returns a plain dict for hypotheses.json
with a verdict of "supported", "not supported" or "unclear".
"""

from __future__ import annotations

import math
from itertools import permutations
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from analysis import bootstrap
from analysis.rankings import Rankings
from analysis.scores import ALL_GAITS, tally

ORIGINAL_H1 = {"agree": 862, "trials": 882, "share": 862 / 882, "participants": 49}
CHANCE_AGREEMENT = 1 / 3  # would-interact picked at random among three panels
DECISIVE = 0.95  # bootstrap probability for H3/H4 verdicts


def h1_interaction(r: Rankings, weights: np.ndarray) -> dict[str, Any]:
    """Share of trials where most natural == would interact, with a participant-bootstrap CI."""
    n_people = len(r.participants)
    agree = np.bincount(r.participant, weights=(r.most == r.interact).astype(float), minlength=n_people)[:, None]
    trials = np.bincount(r.participant, minlength=n_people).astype(float)[:, None]
    ci = bootstrap.ratio_intervals([(agree, trials)], weights, bounds=[(0.0, 1.0)])[0]
    share, low, high = float(ci.value[0]), ci.low, ci.high
    verdict = "supported" if low[0] > CHANCE_AGREEMENT else "not supported" if high[0] < CHANCE_AGREEMENT else "unclear"
    return {
        "hypothesis": "H1: the most natural robot is the one people would most like to interact with",
        "agree": int(agree.sum()),
        "trials": int(trials.sum()),
        "share": share,
        "ci_low": float(low[0]),
        "ci_high": float(high[0]),
        "chance": CHANCE_AGREEMENT,
        "original": ORIGINAL_H1,
        "verdict": verdict,
        "test": "supported when the 95% CI lies above chance (1/3)",
    }


def _naturalness_by_gait(r: Rankings, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Point (gaits+1, strategies) and resampled (B, gaits+1, strategies) naturalness; baseline 0."""
    t = tally(r)
    shape = (len(t.grid.gaits) + 1, len(t.grid.strategies))
    point = bootstrap.ratio(t.natural_mean, t.natural_shown, np.ones((1, len(r.participants))))[0].reshape(shape)
    resampled = bootstrap.ratio(t.natural_mean, t.natural_shown, weights).reshape(-1, *shape)
    point[:, 0] = 0.0
    resampled[:, :, 0] = 0.0
    return point, resampled


def h3_h4_extremes(r: Rankings, weights: np.ndarray, real_dog: str) -> tuple[dict[str, Any], dict[str, Any]]:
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

    per_gait_h3 = {
        g: {"rank": rank_of(point[i], dog), "naturalness": float(point[i, dog]), "p_most_natural": float(p_top[i])}
        for i, g in enumerate(names)
    }
    per_gait_h4 = {
        g: {"rank": rank_of(point[i], 0), "of": len(r.strategies), "p_least_natural": float(p_bottom[i])}
        for i, g in enumerate(names)
    }
    h3 = {
        "hypothesis": f"H3: the real-dog strategy ({real_dog}) is the most natural",
        "per_gait": per_gait_h3,
        "verdict": _verdict(p_top[-1]),
        "test": "bootstrap probability of ranking first overall: supported >= 0.95, not supported <= 0.05",
        "original": "not supported (real-dog scored below the fixed baseline)",
    }
    h4 = {
        "hypothesis": f"H4: the fixed baseline ({r.strategies[0]}) is the least natural",
        "per_gait": per_gait_h4,
        "verdict": _verdict(p_bottom[-1]),
        "test": "bootstrap probability that every strategy scores above the baseline overall: "
        "supported >= 0.95, not supported <= 0.05",
        "original": "not supported (stiffness and real-dog scored below fixed)",
    }
    return h3, h4


def _verdict(probability: float) -> str:
    return "supported" if probability >= DECISIVE else "not supported" if probability <= 1 - DECISIVE else "unclear"


def exact_rank_tests(x: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """Spearman's rho and Kendall's tau of x vs y, with exact permutation p-values over all n! orders of y."""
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
    return {
        "n": n,
        "spearman_rho": rho,
        "kendall_tau": tau,
        "spearman_p_two_sided": float(np.mean(np.abs(rhos) >= abs(rho) - eps)),
        "spearman_p_one_sided": float(np.mean(rhos >= rho - eps)),
        "kendall_p_two_sided": float(np.mean(np.abs(taus) >= abs(tau) - eps)),
        "kendall_p_one_sided": float(np.mean(taus >= tau - eps)),
        "smallest_possible_p_two_sided": 2 / math.factorial(n),
    }


def h2_efficiency(r: Rankings, weights: np.ndarray, cot: pd.DataFrame | None, source: str = "") -> dict[str, Any]:
    """H2 pooled over the gaits (the verdict) and per gait (descriptive), naturalness against efficiency (−CoT).

    `cot` holds (gait, strategy, cot) at the filmed commands; `source` says where it came from.
    """
    base = {
        "hypothesis": "H2: more natural strategies are more energy-efficient (lower cost of transport)",
        "test": "pooled over the gaits: Pearson correlation of naturalness and −CoT over the strategy × gait "
        "points, both centred within each gait, exact permutation p over every within-gait reordering "
        "(one-sided: positive association), bootstrap CI over participants; per gait: Spearman and "
        "Kendall over the strategies and the baseline, exact permutation p",
    }
    if cot is None:
        return {
            **base,
            "verdict": "not tested",
            "note": "no CoT: neither a sweep (--cot), nor run logs of the stimuli, nor a cot in the table of its "
            "outside clips (clips.csv)",
        }
    point, resampled = _naturalness_by_gait(r, weights)
    costs = np.array([[_cot_of(cot, gait, s) for s in r.strategies] for gait in r.gaits])  # (gaits, strategies)
    per_gait: dict[str, Any] = {}
    for g, gait in enumerate(r.gaits):
        known = np.isfinite(costs[g]) & np.isfinite(point[g])
        if known.sum() < 3:
            per_gait[gait] = {"note": f"CoT known for {int(known.sum())} strategies at the filmed command; need 3"}
            continue
        if np.ptp(costs[g][known]) == 0 or np.ptp(point[g][known]) == 0:
            per_gait[gait] = {"note": "naturalness or CoT is the same for every strategy: no rank correlation"}
            continue
        per_gait[gait] = {
            **exact_rank_tests(point[g][known], -costs[g][known]),
            "strategies": [s for s, k in zip(r.strategies, known, strict=True) if k],
            "naturalness": point[g][known].tolist(),
            "cot": costs[g][known].tolist(),
        }
    pooled = pooled_efficiency(point[:-1, 1:], resampled[:, :-1, 1:], costs[:, 1:], r.gaits, r.strategies[1:])
    tested = [v for v in per_gait.values() if "spearman_p_one_sided" in v]
    n_max = max((v["n"] for v in tested), default=0)
    weakness = (
        f"Per gait, with only {n_max} strategies there are {math.factorial(n_max)} possible orders: the smallest "
        f"attainable two-sided p is {2 / math.factorial(n_max):.3f}, and one swapped pair changes Spearman's rho "
        f"by {6 * 2 / (n_max * (n_max**2 - 1)):.2f}. With 4 strategies (the paper's) no ordering can reach "
        "two-sided p < 0.05 (2/24 = 0.083), which is why the verdict rests on the pooled test."
        if n_max
        else ""
    )
    used = [
        {"gait": gait, "strategy": s, "cot": float(costs[g, k]), "naturalness": float(point[g, k])}
        for g, gait in enumerate(r.gaits)
        for k, s in enumerate(r.strategies)
    ]
    return {
        **base,
        "cot_source": source,
        "cot_used": used,  # every (gait, strategy) point H2 had, NaN where no CoT or no score
        "pooled": pooled,
        "per_gait": per_gait,
        "verdict": pooled.get("verdict", "not tested"),
        "weakness": weakness,
        "original": "unclear",
    }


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
) -> dict[str, Any]:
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
        return {
            "verdict": "not tested",
            "points": points,
            "note": "CoT and naturalness known for fewer than 3 strategy × gait points in gaits with 2 or more",
        }
    x = np.concatenate([natural[g, groups[g]] - natural[g, groups[g]].mean() for g in used])
    y = np.concatenate([costs[g, groups[g]].mean() - costs[g, groups[g]] for g in used])  # −CoT, centred
    if (x @ x) * (y @ y) == 0:
        return {
            "verdict": "not tested",
            "points": points,
            "note": "naturalness or CoT does not vary within any gait: no correlation to test",
        }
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
    return {
        "points": points,
        "gaits": [gaits[g] for g in used],
        "strategies": {gaits[g]: [strategies[i] for i in groups[g]] for g in used},
        "pearson_r": r,
        "ci_low": float(low),
        "ci_high": float(high),
        "p_one_sided": p_one,
        "p_two_sided": p_two,
        "permutations": int(null.size),
        "exact": exact,
        "smallest_possible_p_one_sided": 1 / null.size if exact else 1 / (1 + null.size),
        "verdict": verdict,
    }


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
