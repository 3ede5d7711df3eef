"""`spinestudy stimuli`: the study file in, every clip and its manifest out.

Stages, each skipping work already on disk:
1. simulate each (gait, strategy) once through sim.batch (Dask, cached by the run's digest);
2. render each run to a master clip of the panel's central columns, all strategies of a
   gait from one shared camera path (cached by a key over the gait's runs, the render
   settings and the camera);
3. splice every triad variant of the design, and the practice clip (cached by a key over
   its masters' contents in panel order and the splice settings, recorded beside the clip);
4. write manifest.json (docs/stimulus-manifest.md) atomically, last, so a manifest
   never names a clip that is not there.
An unstable or failed run stops the pipeline before any clip is made from it.
"""

from __future__ import annotations

import hashlib
import json
import logging
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict
from pathlib import Path
from typing import Any

import click
from tqdm import tqdm

from render.camera import CameraSettings, load_camera
from render.clip import load_motion, plan_shot, render_run, shared_camera
from render.design import Clip, describe_balance, make_design
from render.splice import splice_clips
from render.video import CLIP_CRF, VideoInfo, probe
from sim.batch import check_output_dir, run_batch
from sim.run import RunConfig
from spinestudy.errors import SpineStudyError
from spinestudy.files import write_atomic
from spinestudy.study import DEFAULT_STUDY_FILE, RenderSettings, Study, load_study

SCHEMA = 1
MANIFEST = "manifest.json"
RUNS, MASTERS, CLIPS = "runs", "masters", "clips"
PRACTICE = "practice"
RENDER_VERSION = 2  # bump when the scene changes, so cached masters are redrawn
SPLICE_VERSION = 1  # bump when splicing changes, so cached clips are spliced again
SPLICE_PANEL_WIDTH = 0  # masters are already cropped to the panel
SPLICE_RECORD = ".splice.json"  # beside each clip: its key, SHA-256 and decoded size

log = logging.getLogger(__name__)

RunKey = tuple[str, str]  # (gait, strategy)


def run_configs(study: Study) -> dict[RunKey, RunConfig]:
    """One run per gait and strategy (the baseline included), at the gait's command."""
    return {
        (gait, strategy): RunConfig.create(
            gait=gait, strategy=strategy, cmd_vx=command.vx, cmd_wz=command.wz, duration=study.duration_s,
            compat=study.study.compat,
        )
        for gait, command in study.gaits.items()
        for strategy in (study.baseline, *study.strategies)
    }


def simulate_runs(study: Study, out: Path, scheduler: str | None, workers: int | None) -> dict[RunKey, Path]:
    """Run directories of every (gait, strategy); stops on the first failed or unstable run."""
    configs = run_configs(study)
    report = run_batch(list(configs.values()), out / RUNS, scheduler, workers, desc="simulate")
    for (gait, strategy), outcome in zip(configs, report.outcomes):
        where = f"run {gait}/{strategy} ({outcome.run_dir})"
        if outcome.meta is None:
            raise SpineStudyError(f"{where} failed: {outcome.error}; no clips were made")
        if not outcome.meta["stable"]:
            raise SpineStudyError(
                f"{where} is unstable: the robot fell at t = {outcome.meta['fall_time']} s "
                f"({outcome.meta['fall_reason']}); no clips were made"
            )
    return {key: outcome.run_dir for key, outcome in zip(configs, report.outcomes)}


def _settings_dict(settings: RenderSettings) -> dict[str, int]:
    return {"width": settings.width, "height": settings.height, "fps": settings.fps, "panel_width": settings.panel_width}


def _master_key(gait_runs: Sequence[Path], run_dir: Path, settings: RenderSettings, camera: CameraSettings) -> str:
    """Digest of everything a master clip depends on: its run, its gait's camera path, the look."""
    payload = {
        "run": run_dir.name,
        "gait_runs": sorted(p.name for p in gait_runs),
        "render": _settings_dict(settings),
        "camera": camera.to_dict(),
        "version": RENDER_VERSION,
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def _single_threaded_gl() -> None:
    """One llvmpipe thread per worker process: the pool already uses every core."""
    os.environ["LP_NUM_THREADS"] = "1"


def _parallel(jobs: Sequence[tuple[Callable[..., Any], tuple[Any, ...]]], workers: int, desc: str) -> list[Any]:
    """Results of independent jobs run in worker processes, in job order; the first error stops the stage."""
    if not jobs:
        return []
    context = multiprocessing.get_context("spawn")  # no GL or Dask state inherited by a fork
    with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=context, initializer=_single_threaded_gl) as pool:
        futures = [pool.submit(function, *arguments) for function, arguments in jobs]
        with tqdm(total=len(futures), desc=desc, unit="clip") as bar:
            for future in as_completed(futures):
                try:
                    future.result()
                except BaseException:
                    for pending in futures:
                        pending.cancel()
                    raise
                bar.update()
    return [future.result() for future in futures]


def render_masters(
    study: Study, runs: dict[RunKey, Path], out: Path, camera: CameraSettings, workers: int
) -> dict[RunKey, Path]:
    """One master clip per run; every strategy of a gait shares the gait's camera path."""
    masters: dict[RunKey, Path] = {}
    jobs = []
    for gait in study.gaits:
        keys = [key for key in runs if key[0] == gait]
        shots = shared_camera([plan_shot(load_motion(runs[key]), study.render.fps, camera) for key in keys])
        for key, shot in zip(keys, shots):
            digest = _master_key([runs[k] for k in keys], runs[key], study.render, camera)
            path = out / MASTERS / f"{key[0]}-{key[1]}-{digest}.webm"
            masters[key] = path
            if not path.exists():
                jobs.append((render_run, (runs[key], path, study.render, camera, shot, study.render.panel_width)))
    _parallel(jobs, workers, "render")
    return masters


def practice_clip(study: Study) -> Clip:
    """Shown once before the trials: the first gait's baseline in all three panels, so nothing is compared."""
    gait = next(iter(study.gaits))
    return Clip(gait, (study.baseline, study.baseline), 0, (study.baseline,) * 3)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _splice_key(master_digests: Sequence[str]) -> str:
    """Digest of everything a spliced clip depends on: its masters' contents in panel order, the splice settings."""
    payload = {"masters": list(master_digests), "panel_width": SPLICE_PANEL_WIDTH, "crf": CLIP_CRF, "version": SPLICE_VERSION}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def _record_path(clip: Path) -> Path:
    return clip.with_name(f"{clip.stem}{SPLICE_RECORD}")


def _splice_and_probe(paths: list[Path], out: Path, key: str) -> tuple[VideoInfo, str]:
    """A worker's job: splice the masters, decode the result for the manifest, record both under the clip's key."""
    splice_clips(paths, out, panel_width=SPLICE_PANEL_WIDTH, crf=CLIP_CRF)
    info, sha256 = probe(out), _sha256(out)
    record = {"key": key, "sha256": sha256, "video": asdict(info)}
    write_atomic(_record_path(out), lambda partial: partial.write_text(json.dumps(record) + "\n", encoding="utf-8"))
    return info, sha256


def _reusable(out: Path, key: str) -> tuple[VideoInfo, str] | None:
    """What a clip spliced earlier from the same inputs recorded, if the file is still the one it wrote."""
    try:
        record = json.loads(_record_path(out).read_text(encoding="utf-8"))
        if record["key"] != key or not out.is_file() or _sha256(out) != record["sha256"]:
            return None
        return VideoInfo(**record["video"]), record["sha256"]
    except (OSError, ValueError, KeyError, TypeError):  # no record, or one this version cannot read: splice again
        return None


def splice_design(
    files: Sequence[tuple[Clip, Path]], masters: dict[RunKey, Path], workers: int
) -> list[tuple[VideoInfo, str]]:
    """(video info, SHA-256) of every clip, splicing only those whose record is missing or stale."""
    digests = {key: _sha256(path) for key, path in masters.items()}
    results: list[tuple[VideoInfo, str] | None] = []
    jobs = []
    for clip, path in files:
        panels = [(clip.gait, name) for name in clip.panels]
        key = _splice_key([digests[panel] for panel in panels])
        results.append(_reusable(path, key))
        if results[-1] is None:
            jobs.append((_splice_and_probe, ([masters[panel] for panel in panels], path, key)))
    log.info("splice: %d clips to splice, %d unchanged and reused", len(jobs), len(files) - len(jobs))
    spliced = iter(_parallel(jobs, workers, "splice"))
    return [result or next(spliced) for result in results]


def clip_entry(
    clip: Clip, path: Path, info: VideoInfo, sha256: str, runs: dict[RunKey, Path], out: Path, study: Study
) -> dict[str, Any]:
    practice = path.stem == PRACTICE
    return {
        "clip_id": PRACTICE if practice else clip.clip_id,
        "gait": clip.gait,
        "triad": PRACTICE if practice else clip.triad,
        "variant": clip.variant,
        "panels": list(clip.panels),
        "file": path.relative_to(out).as_posix(),
        "sha256": sha256,
        "duration_s": info.duration_s,
        "width": info.width,
        "height": info.height,
        "fps": info.fps,
        "runs": [runs[clip.gait, name].relative_to(out).as_posix() for name in clip.panels],
        "render": _settings_dict(study.render),
    }


def write_manifest(out: Path, manifest: dict[str, Any]) -> Path:
    path = out / MANIFEST
    write_atomic(path, lambda partial: partial.write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8"))
    return path


def build_stimuli(
    study: Study, out: Path, camera: CameraSettings, workers: int | None = None, scheduler: str | None = None
) -> dict[str, Any]:
    """The whole stage; returns the manifest it wrote."""
    out = Path(out).absolute()
    check_output_dir(out)
    workers = workers or os.cpu_count() or 1
    design = make_design(study)
    runs = simulate_runs(study, out, scheduler, workers)
    masters = render_masters(study, runs, out, camera, workers)
    practice = (practice_clip(study), out / CLIPS / f"{PRACTICE}.webm")
    files = [practice, *((clip, out / CLIPS / f"{clip.clip_id}.webm") for clip in design)]
    spliced = splice_design(files, masters, workers)
    entries = [clip_entry(clip, path, info, sha256, runs, out, study) for (clip, path), (info, sha256) in zip(files, spliced)]
    manifest = {
        "schema": SCHEMA,
        "study": study.name,
        "seed": study.seed,
        "baseline": study.baseline,
        "strategies": list(study.strategies),
        "variants": study.variants,
        "render": {**_settings_dict(study.render), "camera": camera.to_dict()},
        "practice": entries[0],
        "clips": entries[1:],
    }
    write_manifest(out, manifest)
    return manifest


@click.command("stimuli")
@click.option("--study", "study_file", default=DEFAULT_STUDY_FILE, show_default=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", default=Path("data/stimuli"), show_default=True, type=click.Path(file_okay=False, path_type=Path))
@click.option("--camera", "camera_file", type=click.Path(dir_okay=False, path_type=Path), help="TOML file with a [camera] table.")
@click.option("--workers", type=click.IntRange(1, 64), help="Processes for simulating, rendering and splicing (default: all cores).")
@click.option("--scheduler", help="Dask scheduler address for the simulations (default: a local cluster).")
def stimuli(study_file: Path, out: Path, camera_file: Path | None, workers: int | None, scheduler: str | None) -> None:
    """Simulate, render and splice every clip of the study, and write its manifest."""
    study = load_study(study_file)
    camera = load_camera(camera_file) if camera_file else CameraSettings()
    for line in describe_balance(make_design(study)):
        click.echo(line)
    manifest = build_stimuli(study, out, camera, workers, scheduler)
    click.echo(f"wrote {out / MANIFEST}: {len(manifest['clips'])} clips and a practice clip")
