"""A cold `spinestudy stimuli` build against just encoding its final clips, in the same run.

1. The full build of the study (default data/study.toml: 18 triads, 54 clips, the practice
   clip and the 2 attention-check traps) into an empty folder: simulate, check, render,
   encode, review, manifest.
2. The unavoidable work: encoding the same 57 final clips again in every format from their
   panels already drawn (rendered untimed beforehand), with the same workers.
Prints wall time and CPU time (this process and its reaped children, the simulation's
Dask workers and the pool's processes included) of both, their ratios and the load.

    nice -n 5 .venv/bin/python bench/stimuli.py [--study data/study.toml] [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]


def _cpu_s() -> float:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def timed(work: Callable[[], object]) -> tuple[float, float]:
    wall, cpu = time.perf_counter(), _cpu_s()
    work()
    return time.perf_counter() - wall, _cpu_s() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", type=Path, default=Path("data/study.toml"))
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()

    from render.camera import CameraSettings
    from render.design import make_design
    from render.stimuli import (
        PANEL_STORES,
        build_stimuli,
        clip_keys,
        clip_plans,
        encode_clips,
        plan_panels,
        render_stores,
        trap_plans,
    )
    from sim.runlog import read_run
    from spinestudy.study import load_study

    study, camera = load_study(args.study), CameraSettings()
    print(f"load before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "cold"
        manifest: dict[str, object] = {}
        cold = timed(lambda: manifest.update(build_stimuli(study, out, camera, args.workers)))
        clips = 1 + len(manifest["clips"]) + len(manifest["attention"])  # type: ignore[arg-type]
        print(f"cold build: {clips} clips in {cold[0]:.1f} s wall, {cold[1]:.1f} s CPU; load {os.getloadavg()[0]:.2f}")

        plans = clip_plans(study, make_design(study)) + trap_plans(study)  # the build's final clips, traps too
        runs = {
            (m.meta.gait, m.meta.strategy): m.run_dir
            for m in (read_run(d) for d in (out / "runs").iterdir() if d.is_dir())
        }
        panels = plan_panels(study, runs, camera)
        scratch = Path(folder) / "encode-only"
        needed = sorted({k for plan in plans for k in plan.panels})
        stores = render_stores(study, needed, panels, scratch, camera, args.workers)  # untimed: what the encodes read
        chosen = list(zip(plans, clip_keys(study, plans, panels), strict=True))
        encode = timed(lambda: encode_clips(study, chosen, stores, scratch, args.workers))
        shutil.rmtree(scratch / PANEL_STORES, ignore_errors=True)
        print(
            f"encode only: {len(chosen)} clips in {encode[0]:.1f} s wall, {encode[1]:.1f} s CPU; "
            f"load {os.getloadavg()[0]:.2f}"
        )
    print(f"cold build / encode only: {cold[0] / encode[0]:.2f} wall, {cold[1] / encode[1]:.2f} CPU")
    print(f"load after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
