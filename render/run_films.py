"""`spinestudy film-runs`: this project's own runs filmed into plain MP4 files and a clip table.

It is the worked example of a study built from outside clips: each (gait, strategy) of the study is
simulated (cached under DIR/runs, as `spinestudy stimuli` caches its runs) and filmed whole, at the
study's `[render]` size and rate and from its gait's shared camera path, into DIR/GAIT-STRATEGY.mp4;
DIR/clips.csv lists the files with the CoT each run recorded. `spinestudy stimuli --from-clips DIR`
then builds the study from those files as from any researcher's clips; since a from-clips panel of a
whole frame is its central crop, it shows what the simulated path draws, after one more encode.
"""

from __future__ import annotations

import csv
import logging
import os
from collections.abc import Callable, Iterator
from pathlib import Path

import av

from render.camera import CameraSettings
from render.clip import Shot, draw_shot
from render.design import make_design
from render.source_clips import CLIP_TABLE, COLUMNS, OPTIONAL_COLUMNS
from render.stimuli import clip_plans, plan_panels, run_parallel, simulate_runs
from render.video import VideoInfo, encode_formats
from sim.control.model import load_robot
from spinestudy.files import write_atomic
from spinestudy.study import RenderSettings, Study

log = logging.getLogger(__name__)


def film_run(shot: Shot, settings: RenderSettings, camera: CameraSettings, path: Path) -> VideoInfo:
    """A worker's job: the whole frame of a run's shot into the H.264 MP4 `path` (atomically)."""

    def frames() -> Iterator[av.VideoFrame]:
        for rgb in draw_shot(load_robot(), shot, settings, camera):
            yield av.VideoFrame.from_ndarray(rgb, format="rgb24").reformat(format="yuv420p")

    return encode_formats(frames(), {"mp4": path}, settings.fps)


def film_runs(
    study: Study,
    out: Path,
    camera: CameraSettings,
    workers: int | None = None,
    scheduler: str | None = None,
    say: Callable[[str], object] = log.info,
) -> Path:
    """Every (gait, strategy) of the study as OUT/GAIT-STRATEGY.mp4 and OUT/clips.csv; returns the table."""
    out = Path(out).absolute()
    plans = clip_plans(study, make_design(study))
    runs, metas = simulate_runs(study, plans, out, scheduler, workers or os.cpu_count() or 1, say)
    panels = plan_panels(study, runs, camera)
    files = {key: out / f"{key[0]}-{key[1]}.mp4" for key in runs}
    jobs = [(film_run, (panels[key[0], key].shot, study.render, camera, files[key])) for key in runs]
    run_parallel(jobs, workers or os.cpu_count() or 1, "film", "run", scheduler)

    def write(partial: Path) -> None:
        with partial.open("w", newline="", encoding="utf-8") as handle:
            table = csv.writer(handle)
            table.writerow([*COLUMNS, *OPTIONAL_COLUMNS])
            for (gait, strategy), path in files.items():
                cot = metas[gait, strategy].cot
                table.writerow([strategy, gait, path.name, "" if cot is None else f"{cot:.6g}"])

    write_atomic(out / CLIP_TABLE, write)
    return out / CLIP_TABLE
