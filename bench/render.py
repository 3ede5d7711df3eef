"""Frames per second of the renderer, alone and with VP9 encoding, for a 10 s clip at 640x480.

Pinned to one CPU core with llvmpipe rendering in the calling thread, so the
figure is what one worker of `spinestudy stimuli` gets. Without --run it
simulates a 10 s run first (not timed).

    .venv/bin/python bench/render.py [--run RUN_DIR] [--seconds 10]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

# this file's folder comes first on sys.path and its name would hide the render package
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
os.environ.setdefault("LP_NUM_THREADS", "0")  # llvmpipe rasterises in the calling thread: one core


def _simulated_run(folder: Path, seconds: float) -> Path:
    from sim.run import RunConfig, simulate

    for gait, vx in (("walk", 0.3), ("stand", 0.0)):
        try:
            config = RunConfig.create(gait=gait, strategy="fixed", cmd_vx=vx, cmd_wz=0.0, duration=seconds)
            return simulate(config, folder / gait).run_dir
        except Exception as err:  # the walking controller may not exist yet; the stand run is enough to time frames
            print(f"({gait} run unavailable: {err})")
    raise SystemExit("no run could be simulated")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, help="a run directory (default: simulate one)")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--fps", type=int, default=30)
    args = parser.parse_args()

    from render.camera import CameraSettings
    from render.clip import draw_shot, load_motion, plan_shot
    from render.video import MASTER_CRF, CLIP_CRF, encode_clip
    from sim.model import load_robot

    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    with tempfile.TemporaryDirectory() as folder:
        run = args.run or _simulated_run(Path(folder), args.seconds)
        camera, model = CameraSettings(), load_robot()
        shot = plan_shot(load_motion(run), args.fps, camera)
        print(f"run {run}: {shot.frames} frames at {args.width}x{args.height}, {args.fps} fps, shadows on, one core")

        def timed(label: str, work: Callable[[], object]) -> None:
            wall, cpu = time.perf_counter(), time.process_time()
            work()
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            print(f"{label:<28} {shot.frames / wall:7.1f} fps wall   {shot.frames / cpu:7.1f} fps per CPU second")

        def render_only() -> None:
            for _ in draw_shot(model, shot, args.width, args.height, camera):
                pass

        timed("render", render_only)
        for name, crf in (("master", MASTER_CRF), ("clip", CLIP_CRF)):
            path = Path(folder) / f"{name}.webm"
            timed(f"render + encode (crf {crf})", lambda: encode_clip(draw_shot(model, shot, args.width, args.height, camera), path, args.fps, crf))


if __name__ == "__main__":
    main()
