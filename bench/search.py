"""Search efficiency: trials Optuna's TPE needs to reach the cost of the original's published optimum,
against the paper's grid on the same family, in the same run.

The target is the cost, in this simulator, of the original's published parameters for the family and
gait (sim/config/original-strategies.toml). TPE runs without the seeds (enqueued, the original's own
point is trial 1 and hits by construction; the shipped point, itself the best of an earlier search, costs
less, so a seeded search also hits at trial 1 or 2) from several sampler seeds, each stopping at the first
trial at or below the target; a seed that does not get there within --max-trials counts as --max-trials,
which only flatters the grid. The whole grid is too big to run for the time family (6144 points), so
the grid is measured by a random sample of its points (Optuna's grid sampler, random order,
--grid-trials of them): with K of its N points at or below the target, a random order needs
(N + 1) / (K + 1) trials on average to the first hit; K / N is estimated from the sample, with its 95 %
Clopper-Pearson interval (K >= 1 when the original's point lies on the grid). With --target grid-best
the target is instead the best cost of that grid sample (about 1 in --grid-trials points reach it), so
the ratio measures how fast a sampler finds the best rather than how rare the original's cost is. Runs
are cached in OUT/FAMILY-GAIT/runs, so a rerun costs only what is new. A few hundred 10 s runs: run it
under nice.

    .venv/bin/python bench/search.py [--family time] [--gait trot] [--seeds 3] [--max-trials 80]
                                     [--grid-trials 80] [--workers 2] [--out /tmp/bench-search]
                                     [--target original|grid-best]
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
from sim.experiments.optimiser import SearchSettings, run_search
from sim.experiments.search import ORIGINAL_STRATEGY_FILE, evaluate, load_grid, search_config


def first_hit(candidates: pd.DataFrame, target: float) -> int | None:
    """1-based trial count at which a stable trial first costs target or less."""
    hits = candidates[candidates.stable & (candidates.cost <= target + 1e-9)]
    return None if hits.empty else int(hits.trial.min()) + 1


def expected_trials(size: int, hits: float) -> float:
    """Mean trials to the first of `hits` good points among `size`, drawn in a random order without replacement."""
    return (size + 1) / (hits + 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", default="time")
    parser.add_argument("--gait", default="trot")
    parser.add_argument("--seeds", type=int, default=3)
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
    args = parser.parse_args()
    load_before, started = os.getloadavg()[0], time.perf_counter()

    grid = load_grid(args.family)
    original = strategy_params(grid.strategy, args.gait, ORIGINAL_STRATEGY_FILE)
    shipped = strategy_params(grid.strategy, args.gait)
    out = args.out / f"{args.family}-{args.gait}"
    out.mkdir(parents=True, exist_ok=True)
    original_cost = evaluate(search_config(grid, args.gait, original), out / "original-run", grid.weights)["cost"]
    if original_cost is None:
        raise SystemExit("the original's published parameters are unstable in this simulator: no target")
    shipped_cost = evaluate(search_config(grid, args.gait, shipped), out / "shipped-run", grid.weights)["cost"]
    target, on_grid = original_cost, original in grid.candidates()

    def search(method: str, seed: int, trials: int) -> pd.DataFrame:
        """TPE stops at its first hit; the grid runs its whole budget, so its hit share is unbiased."""
        where = out / f"{method}-{seed}"
        settings = SearchSettings(
            family=args.family, gait=args.gait, method=method, trials=trials, timeout_s=None, out=where,
            storage=None, study_name=None, seed=seed, enqueue_seeds=False,
            stop_at_cost=target if method == "optuna" else None,
        )  # fmt: skip
        run_search(settings, workers=args.workers)
        return pd.read_csv(where / "candidates.csv")

    sample = search("grid", 0, args.grid_trials)
    if args.target == "grid-best":  # a cost about 1 in grid-trials points reach: how well a sampler finds the best
        target, on_grid = float(sample[sample.stable].cost.min()), True
    tpe = [first_hit(search("optuna", seed, args.max_trials), target) for seed in range(args.seeds)]
    n, size = len(sample), grid.size()
    hits = int((sample.stable & (sample.cost <= target + 1e-9)).sum())
    low, high = (
        (beta.ppf(0.025, hits, n - hits + 1) if hits else 0.0),
        (beta.ppf(0.975, hits + 1, n - hits) if hits < n else 1.0),
    )
    floor = 1.0 if on_grid else 0.0  # the target's own grid point reaches it
    k_mid, k_low, k_high = (max(share * size, floor) for share in (hits / n, low, high))
    grid_mid, grid_worst, grid_best = (expected_trials(size, k) for k in (k_mid, k_low, k_high))
    counted = [args.max_trials if t is None else t for t in tpe]
    tpe_median = statistics.median(counted)

    named = (
        f"the original's published parameters' cost {target:.4f} ({'on' if on_grid else 'off'} the paper's grid)"
        if args.target == "original"
        else f"the best cost of the {n} grid points drawn, {target:.4f} (the original's costs {original_cost:.4f})"
    )
    print(
        f"search efficiency, {args.family} {args.gait}: target = {named}; "
        f"the shipped parameters cost {shipped_cost:.4f}"
    )
    print(
        f"  load average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after on {os.cpu_count()} cores; "
        f"{time.perf_counter() - started:.0f} s wall"
    )
    print(
        f"  TPE without seeds, trials to reach the target per sampler seed: {tpe} (None = not within "
        f"{args.max_trials}, counted as {args.max_trials}); median {tpe_median:g}"
    )
    if args.target == "original":
        print(
            f"  TPE seeded: 1 trial (the original's own point); with only the shipped seed: "
            f"{1 if shipped_cost is not None and shipped_cost <= target + 1e-9 else 'more than 1'}"
        )
    print(
        f"  grid ({size} points): {hits} of {n} randomly drawn points reach the target (first at trial "
        f"{first_hit(sample, target)}), K/N = {hits / n:.3f} (95 % CI {low:.3f}-{high:.3f}); a random order "
        f"needs (N+1)/(K+1) = {grid_mid:.1f} trials on average ({grid_best:.1f}-{grid_worst:.1f})"
    )
    print(
        f"  ratio grid / TPE (median): {grid_mid / tpe_median:.1f}x ({grid_best / tpe_median:.1f}-"
        f"{grid_worst / tpe_median:.1f}x over the CI of K/N; target >= 10x)"
    )
    print(
        f"  the paper's grid search as a method runs all {size} points before it returns its best: "
        f"{size / tpe_median:.0f}x the median TPE trials to the target (the first-hit ratio above is the strict one)"
    )


if __name__ == "__main__":
    main()
