"""Search efficiency: trials Optuna's TPE needs to reach the cost of the original's published optimum,
against the paper's grid on the same family, in the same run.

The target is the cost, in this simulator, of the original's published parameters for the family and
gait (sim/config/original-strategies.toml). TPE runs without the seeds (they would hit the target at
trial 1) from several sampler seeds, each stopping at the first trial at or below the target. The grid
runs in a random order (Optuna's grid sampler) for its whole budget; the expected number of grid trials
to the first hit in a random order is (N + 1) / (k + 1), k the grid points at or below the target,
estimated from their share among the points it evaluated (a random sample of the grid). Runs are cached in OUT/runs,
so a rerun costs only what is new. Several hundred 10 s runs: run it under nice on an idle machine.

    .venv/bin/python bench/search.py [--family stiffness] [--gait walk] [--seeds 3] [--max-trials 150]
                                     [--grid-trials 200] [--workers 2] [--out /tmp/bench-search]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import pandas as pd

from sim.optimiser import SearchSettings, run_search
from sim.search import ORIGINAL_STRATEGY_FILE, evaluate, load_grid, search_config
from sim.strategies import strategy_params


def first_hit(candidates: pd.DataFrame, target: float) -> int | None:
    """1-based trial count at which a stable trial first costs target or less."""
    hits = candidates[candidates.stable & (candidates.cost <= target + 1e-9)]
    return None if hits.empty else int(hits.trial.min()) + 1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", default="stiffness")
    parser.add_argument("--gait", default="walk")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--max-trials", type=int, default=150)
    parser.add_argument("--grid-trials", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("/tmp/bench-search"))
    args = parser.parse_args()
    load_before, started = os.getloadavg()[0], time.perf_counter()

    grid = load_grid(args.family)
    original = strategy_params(grid.strategy, args.gait, ORIGINAL_STRATEGY_FILE)
    config = search_config(grid, args.gait, original)
    args.out.mkdir(parents=True, exist_ok=True)
    target = evaluate(config, args.out / "original-run", grid.weights)["cost"]
    if target is None:
        raise SystemExit("the original's published parameters are unstable in this simulator: no target")

    def search(method: str, seed: int, trials: int) -> pd.DataFrame:
        """TPE stops at its first hit; the grid runs its whole budget, so its hit share is unbiased."""
        out = args.out / f"{method}-{seed}"
        settings = SearchSettings(
            family=args.family, gait=args.gait, method=method, trials=trials, timeout_s=None, out=out,
            storage=None, study_name=None, seed=seed, enqueue_seeds=False,
            stop_at_cost=target if method == "optuna" else None,
        )  # fmt: skip
        run_search(settings, workers=args.workers)
        return pd.read_csv(out / "candidates.csv")

    tpe = [first_hit(search("optuna", seed, args.max_trials), target) for seed in range(args.seeds)]
    grid_trials = search("grid", 0, args.grid_trials)
    grid_hit = first_hit(grid_trials, target)
    evaluated = len(grid_trials)
    share = (grid_trials.stable & (grid_trials.cost <= target + 1e-9)).sum() / evaluated
    expected_grid = (grid.size() + 1) / (share * grid.size() + 1)

    reached = [n for n in tpe if n is not None]
    print(f"search efficiency, {args.family} {args.gait}: target = the original's published parameters' cost {target:.4f}")
    print(f"  load average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after on {os.cpu_count()} cores; "
          f"{time.perf_counter() - started:.0f} s wall")
    print(f"  TPE (no seeds), trials to reach it: {tpe} (None = not within {args.max_trials}); "
          f"median {statistics.median(reached) if reached else 'n/a'}")
    print(f"  grid ({grid.size()} points, random order): first reached at trial {grid_hit} of {evaluated} evaluated; "
          f"{share:.1%} of the evaluated points reach it, so a random order needs {expected_grid:.0f} trials on average")
    if reached:
        print(f"  ratio grid / TPE (medians): {expected_grid / statistics.median(reached):.1f}x (target >= 10x)")


if __name__ == "__main__":
    main()
