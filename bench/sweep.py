"""Sweep throughput (runs per minute) with 1 and with 2 Dask workers, in the same run.

Each measurement simulates the same small walk grid into a fresh cache, so nothing is
reused; the ratio is the parallel speed-up (target >= 1.7x on 2 cores). Run it on an
otherwise idle machine:  .venv/bin/python bench/sweep.py [--runs 8] [--duration 4]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from sim.experiments.batch import run_batch
from sim.experiments.sweep import sweep_configs


def throughput(workers: int, runs: int, duration: float) -> float:
    speeds = [round(0.2 + 0.05 * i, 2) for i in range(runs)]
    configs = sweep_configs("walk", ["fixed"], speeds, [0.0], duration)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        report = run_batch(configs, Path(tmp) / "runs", workers=workers, desc=f"{workers} worker(s)")
        elapsed = time.perf_counter() - start
    if report.failed:
        raise SystemExit(f"{report.failed} benchmark runs failed")
    return report.simulated / elapsed * 60.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=8, help="runs per measurement")
    parser.add_argument("--duration", type=float, default=4.0, help="simulated seconds per run")
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    one = throughput(1, args.runs, args.duration)
    two = throughput(2, args.runs, args.duration)
    print(f"sweep throughput, {args.runs} walk runs of {args.duration:g} s each (cluster start-up included)")
    print(f"  load average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after on {os.cpu_count()} cores")
    print(f"  1 worker : {one:7.1f} runs/min")
    print(f"  2 workers: {two:7.1f} runs/min")
    print(f"  speed-up : {two / one:7.2f}x (target >= 1.7x)")


if __name__ == "__main__":
    main()
