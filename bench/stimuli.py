"""Today's stimuli against the new: a cold `spinestudy stimuli` build and encoding alone, alternately, in one run.

Two arms of the same study (default data/study.toml: 18 triads, 54 clips, the practice clip and
the 2 attention-check traps):
- "768x480": the size, camera and encoders main shipped before the zoom framing
  (640x480 frames, 256 px panels, the original fixed field of view, VP9 at realtime cpu-used 6
  and H.264 at veryfast, both formats);
- "new": the study file's `[render]` and the default camera and encoders (render/video.py).
Per round and arm:
1. the cold build into an empty folder: simulate, check, render, encode, review, manifest;
2. the unavoidable work: encoding the same 57 final clips again from their panels already drawn
   (rendered untimed beforehand), with the same workers.
The arms take turns within each step, so a change in the machine's load touches both alike.
Prints wall time and CPU time (this process and its reaped children, the simulation's Dask
workers and the pool's processes included) of each, the new arm's ratios to today's, and the load.

    nice -n 5 .venv/bin/python bench/stimuli.py [--study data/study.toml] [--workers 2] [--rounds 1]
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
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--keep", type=Path, help="keep the new arm's last cold build here (a stimuli folder)")
    args = parser.parse_args()

    from contracts.manifest import ManifestFile
    from render.camera import CameraSettings
    from render.design import make_design
    from render.stimuli import (
        build_stimuli,
        clip_keys,
        clip_plans,
        encode_clips,
        plan_panels,
        render_stores,
        trap_plans,
    )
    from render.video import ENCODINGS, Encoding
    from sim.runs.runlog import read_run
    from spinestudy.study import load_study

    shipped = load_study(args.study)
    before = {
        "webm": Encoding(
            "webm",
            "libvpx-vp9",
            {"deadline": "realtime", "cpu-used": "6", "row-mt": "1", "b": "0", "crf": "30"},
            {"fflags": "+bitexact"},
        ),
        "mp4": Encoding(
            "mp4",
            "libx264",
            {"preset": "veryfast", "crf": "21", "profile": "high", "threads": "1"},
            {"movflags": "+faststart"},
        ),
    }
    old_render = {"width": 640, "height": 480, "panel_width": 256, "formats": ("webm", "mp4"), "min_robot_px": 0}
    arms = {
        "768x480": (
            shipped.model_copy(update={"render": shipped.render.model_copy(update=old_render)}),
            CameraSettings(mode="original"),
            before,
        ),
        "new": (shipped, CameraSettings(), ENCODINGS),
    }
    print(f"load before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    cold: dict[str, list[tuple[float, float]]] = {name: [] for name in arms}
    encode: dict[str, list[tuple[float, float]]] = {name: [] for name in arms}
    with tempfile.TemporaryDirectory() as folder:
        for round_ in range(args.rounds):
            for name, (study, camera, encodings) in arms.items():
                out = Path(folder) / f"{name}-{round_}"
                made: list[ManifestFile] = []
                cold[name].append(
                    timed(lambda: made.append(build_stimuli(study, out, camera, args.workers, encodings=encodings)))  # noqa: B023
                )
                clips = 1 + len(made[0].clips) + len(made[0].attention)
                wall, cpu = cold[name][-1]
                width = made[0].practice.width
                print(
                    f"round {round_ + 1} {name:>8} cold build: {clips} clips {width} px wide in {wall:.1f} s wall, "
                    f"{cpu:.1f} s CPU; load {os.getloadavg()[0]:.2f}"
                )
            for name, (study, camera, encodings) in arms.items():
                out = Path(folder) / f"{name}-{round_}"
                plans = clip_plans(study, make_design(study)) + trap_plans(study)  # the build's final clips, traps too
                runs = {
                    (m.meta.gait, m.meta.strategy): m.run_dir
                    for m in (read_run(d) for d in (out / "runs").iterdir() if d.is_dir())
                }
                panels = plan_panels(study, runs, camera, plans)
                scratch = Path(folder) / f"encode-only-{name}"
                needed = sorted({k for plan in plans for k in plan.panel_keys})
                stores = render_stores(study, needed, panels, scratch, camera, args.workers)  # untimed
                chosen = list(zip(plans, clip_keys(study, plans, panels, encodings), strict=True))
                encode[name].append(
                    timed(lambda: encode_clips(study, chosen, stores, scratch, args.workers, encodings=encodings))  # noqa: B023
                )
                shutil.rmtree(scratch, ignore_errors=True)
                wall, cpu = encode[name][-1]
                print(
                    f"round {round_ + 1} {name:>8} encode only: {len(chosen)} clips in {wall:.1f} s wall, "
                    f"{cpu:.1f} s CPU; load {os.getloadavg()[0]:.2f}"
                )
        if args.keep:
            shutil.copytree(Path(folder) / f"new-{args.rounds - 1}", args.keep, dirs_exist_ok=True)
    for what, figures in (("cold build", cold), ("encode only", encode)):
        ratios = [
            (new[0] / old[0], new[1] / old[1]) for old, new in zip(figures["768x480"], figures["new"], strict=True)
        ]
        print(f"{what}, new / 768x480 per round: " + ", ".join(f"{w:.2f} wall, {c:.2f} CPU" for w, c in ratios))
    print(f"load after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
