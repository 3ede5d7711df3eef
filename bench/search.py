"""Search efficiency: trials each sampler (TPE, multivariate TPE, CMA-ES) needs to reach a target cost,
against a random order of the paper's grid on the same family, in the same run.

The target is the cost, in this simulator, of the original's published parameters for the family and
gait (sim/config/original-strategies.toml). Each method runs without the seeds (enqueued, the original's
own point is trial 1 and hits by construction; the shipped point, itself the best of an earlier search,
costs less, so a seeded search also hits at trial 1 or 2) from --seeds sampler seeds, each stopping at the
first trial at or below the target; a seed that does not get there within --max-trials counts as
--max-trials, which only flatters the grid. The whole grid is too big to run for the time family (6144
points), so the grid is measured by a random sample of its points (Optuna's grid sampler, random order,
--grid-trials of them): with K of its N points at or below the target, a random order needs
(N + 1) / (K + 1) trials on average to the first hit; K / N is estimated from the sample, with its 95 %
Clopper-Pearson interval (K >= 1 when the original's point lies on the grid). With --target grid-best
the target is instead the best cost of that grid sample (about 1 in --grid-trials points reach it), so
the ratio measures how fast a sampler finds the best rather than how rare the original's cost is. Seeds
run in turn, every method per seed, and each result is printed as it comes, so a bench stopped early
still compares the methods on the same seeds. Runs are cached in OUT/FAMILY-GAIT[-dDURATION]/runs, so a
rerun costs only what is new. Hundreds of runs: run it under nice.

    .venv/bin/python bench/search.py [--family time] [--gait trot] [--seeds 5] [--max-trials 80]
                                     [--grid-trials 80] [--workers 2] [--out /tmp/bench-search]
                                     [--target original|grid-best] [--methods optuna,tpe-multivariate,cmaes]
                                     [--duration 10]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import pandas as pd
from scipy.stats import beta

from sim.control.strategies import strategy_params
from sim.defaults import SEARCH_DURATION_S
from sim.experiments.optimiser import SearchSettings, run_search
from sim.experiments.samplers import SEARCH_METHODS
from sim.experiments.search import ORIGINAL_STRATEGY_FILE, evaluate, load_grid, search_config


def first_hit(candidates: pd.DataFrame, target: float) -> int | None:
    """1-based trial count at which a stable trial first costs target or less."""
    hits = candidates[candidates.stable & (candidates.cost <= target + 1e-9)]
    return None if hits.empty else int(hits.trial.min()) + 1


def expected_trials(size: int, hits: float) -> float:
    """Mean trials to the first of `hits` good points among `size`, drawn in a random order without replacement."""
    return (size + 1) / (hits + 1)


def grid_share(hits: int, drawn: int) -> tuple[float, float, float]:
    """K/N of a grid sample and its 95 % Clopper-Pearson interval."""
    low = beta.ppf(0.025, hits, drawn - hits + 1) if hits else 0.0
    high = beta.ppf(0.975, hits + 1, drawn - hits) if hits < drawn else 1.0
    return hits / drawn, float(low), float(high)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", default="time")
    parser.add_argument("--gait", default="trot")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--max-trials", type=int, default=80)
    parser.add_argument("--grid-trials", type=int, default=80)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("/tmp/bench-search"))
    parser.add_argument(
        "--target",
        choices=("original", "grid-best"),
        default="original",
        help="the cost to reach: the original's published parameters', or the best of the grid sample's",
    )
    parser.add_argument("--methods", default="optuna,tpe-multivariate,cmaes", help="the samplers to compare")
    parser.add_argument("--duration", type=float, default=SEARCH_DURATION_S, help="simulated seconds per run")
    args = parser.parse_args()
    methods = args.methods.split(",")
    for method in methods:
        if method not in SEARCH_METHODS or method == "grid":
            raise SystemExit(
                f"unknown sampler {method!r}; valid: {', '.join(m for m in SEARCH_METHODS if m != 'grid')}"
            )
    load_before, started = os.getloadavg()[0], time.perf_counter()

    grid = load_grid(args.family)
    original = strategy_params(grid.strategy, args.gait, ORIGINAL_STRATEGY_FILE)
    shipped = strategy_params(grid.strategy, args.gait)
    suffix = "" if args.duration == SEARCH_DURATION_S else f"-d{args.duration:g}"
    out = args.out / f"{args.family}-{args.gait}{suffix}"
    out.mkdir(parents=True, exist_ok=True)

    def cost(table: dict[str, dict[str, float]], name: str) -> float | None:
        config = search_config(grid, args.gait, table, duration=args.duration)
        value: float | None = evaluate(config, out / name, grid.weights)["cost"]
        return value

    original_cost, shipped_cost = cost(original, "original-run"), cost(shipped, "shipped-run")
    if original_cost is None:
        raise SystemExit("the original's published parameters are unstable in this simulator: no target")
    target, on_grid = original_cost, original in grid.candidates()

    def search(method: str, seed: int, trials: int, stop: float | None) -> pd.DataFrame:
        """A sampler stops at its first hit; the grid runs its whole budget, so its hit share is unbiased."""
        where = out / f"{method}-{seed}"
        settings = SearchSettings(
            family=args.family, gait=args.gait, method=method, trials=trials, timeout_s=None, out=where,
            storage=None, study_name=None, seed=seed, enqueue_seeds=False, stop_at_cost=stop,
            duration_s=args.duration,
        )  # fmt: skip
        run_search(settings, workers=args.workers)
        return pd.read_csv(where / "candidates.csv")

    sample = search("grid", 0, args.grid_trials, None)
    if args.target == "grid-best":  # a cost about 1 in grid-trials points reach: how well a sampler finds the best
        target, on_grid = float(sample[sample.stable].cost.min()), True
    n, size = len(sample), grid.size()
    hits = int((sample.stable & (sample.cost <= target + 1e-9)).sum())
    share, low, high = grid_share(hits, n)
    floor = 1.0 if on_grid else 0.0  # the target's own grid point reaches it
    k_mid, k_low, k_high = (max(p * size, floor) for p in (share, low, high))
    grid_mid, grid_worst, grid_best = (expected_trials(size, k) for k in (k_mid, k_low, k_high))

    named = (
        f"the original's published parameters' cost {target:.4f} ({'on' if on_grid else 'off'} the paper's grid)"
        if args.target == "original"
        else f"the best cost of the {n} grid points drawn, {target:.4f} (the original's costs {original_cost:.4f})"
    )
    shipped_text = "unstable" if shipped_cost is None else f"{shipped_cost:.4f}"
    print(
        f"search efficiency, {args.family} {args.gait}, {args.duration:g} s runs: target = {named}; "
        f"the shipped parameters cost {shipped_text}",
        flush=True,
    )
    print(
        f"  grid ({size} points): {hits} of {n} randomly drawn points reach the target (first at trial "
        f"{first_hit(sample, target)}), K/N = {share:.3f} (95 % CI {low:.3f}-{high:.3f}); a random order "
        f"needs (N+1)/(K+1) = {grid_mid:.1f} trials on average ({grid_best:.1f}-{grid_worst:.1f})",
        flush=True,
    )
    found: dict[str, list[int | None]] = {method: [] for method in methods}
    best: dict[str, list[float]] = {method: [] for method in methods}  # a seed's best stable cost within its budget
    for seed in range(args.seeds):
        for method in methods:
            candidates = search(method, seed, args.max_trials, target)
            found[method].append(first_hit(candidates, target))
            best[method].append(float(candidates[candidates.stable].cost.min()))
            print(f"  seed {seed} {method}: {found[method][-1]} trials, best {best[method][-1]:.4f}", flush=True)

    print(
        f"  load average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after on {os.cpu_count()} cores; "
        f"{time.perf_counter() - started:.0f} s wall"
    )
    medians = {}
    for method, trials in found.items():
        counted = [args.max_trials if t is None else t for t in trials]
        medians[method] = statistics.median(counted)
        print(
            f"  {method}: trials to the target per sampler seed {trials} (None = not within {args.max_trials}, "
            f"counted as {args.max_trials}); median {medians[method]:g}, mean {statistics.mean(counted):.1f}; "
            f"ratio grid / median {grid_mid / medians[method]:.1f}x ({grid_best / medians[method]:.1f}-"
            f"{grid_worst / medians[method]:.1f}x over the CI of K/N); best cost per seed "
            f"{[round(c, 4) for c in best[method]]}, median {statistics.median(best[method]):.4f}"
        )
    if args.target == "original":
        print(
            f"  seeded: 1 trial (the original's own point); with only the shipped seed: "
            f"{1 if shipped_cost is not None and shipped_cost <= target + 1e-9 else 'more than 1'}"
        )
    fastest = min(medians, key=lambda m: medians[m])
    tied = [m for m in medians if medians[m] == medians[fastest]]
    leader = fastest if len(tied) == 1 else "a tie of " + ", ".join(tied)
    print(
        f"  fewest trials (median): {leader}; the paper's grid search as a method runs all {size} points before "
        f"it returns its best: {size / medians[fastest]:.0f}x that median (the first-hit ratios above are the "
        f"strict ones)"
    )


if __name__ == "__main__":
    main()
