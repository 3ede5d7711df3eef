"""Frames per second of the renderer for a 10 s clip: the whole 640x480 frame and the stimuli's 256 px panel.

Pinned to one CPU core with llvmpipe rendering in the calling thread, so the
figure is what one worker of `spinestudy stimuli` gets. Shadows are always on.
Rows: ESTER's meshes with 2x2 supersampling of the robot (the default look), the
same without anti-aliasing, the collision boxes, and the default look with
encoding. Without --run it simulates a 10 s walking run first (not timed).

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
    from sim.runs.run import RunConfig, simulate

    config = RunConfig.create(gait="walk", strategy="fixed", cmd_vx=0.3, cmd_wz=0.0, duration=seconds)
    return simulate(config, folder / "walk").run_dir


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, help="a run directory (default: simulate one)")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--fps", type=int, default=30)
    args = parser.parse_args()

    from render.camera import CameraSettings
    from render.clip import draw_shot, load_motion, plan_shot
    from render.meshes import robot_geometry
    from render.video import encode_formats, i420_frame, i420_planes
    from sim.control.model import load_robot
    from spinestudy.study import RenderSettings

    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    with tempfile.TemporaryDirectory() as folder:
        run = args.run or _simulated_run(Path(folder), args.seconds)
        camera, model = CameraSettings(), load_robot()
        shot = plan_shot(load_motion(run), args.fps, camera)
        for look in ("meshes", "boxes"):
            print(f"{look}: {robot_geometry(model, look).triangles} triangles drawn")  # also builds the caches, untimed
        print(f"run {run}: {shot.frames} frames at {args.fps} fps, shadows on, one core; load {os.getloadavg()[0]:.2f}")

        def timed(label: str, work: Callable[[], object]) -> None:
            wall, cpu = time.perf_counter(), time.process_time()
            work()
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            print(f"{label:<44} {shot.frames / wall:7.1f} fps wall   {shot.frames / cpu:7.1f} fps per CPU second")

        def render(settings: RenderSettings, panel: bool) -> Callable[[], None]:
            def work() -> None:
                for _ in draw_shot(model, shot, settings, camera, panel=panel):
                    pass

            return work

        default = RenderSettings(fps=args.fps, width=640, height=480, panel_width=256)
        rows = [
            ("640x480, meshes, 2x2 supersampled", default, False),
            ("640x480, meshes, no anti-aliasing", default.model_copy(update={"supersample": 1}), False),
            (
                "640x480, boxes, no anti-aliasing",
                default.model_copy(update={"robot_look": "boxes", "supersample": 1}),
                False,
            ),
            ("256x480 panel, meshes, 2x2 supersampled", default, True),
        ]
        for label, settings, panel in rows:
            timed(f"render {label}", render(settings, panel))

        def encoded(paths: dict[str, Path]) -> Callable[[], object]:
            frames = (i420_frame(i420_planes(f)) for f in draw_shot(model, shot, default, camera, panel=True))
            return lambda: encode_formats(frames, paths, args.fps)

        timed("256x480 panel: render + WebM", encoded({"webm": Path(folder) / "a.webm"}))
        timed(
            "256x480 panel: render + WebM + MP4",
            encoded({"webm": Path(folder) / "b.webm", "mp4": Path(folder) / "b.mp4"}),
        )
        print(f"load average at the end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
