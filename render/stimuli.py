"""`spinestudy stimuli`: the study file in, every clip, its review page and its manifest out.

Stages, each skipping work already on disk:
1. simulate each (gait, strategy) once through sim.experiments.batch (Dask, cached by the run's digest);
   an unstable or failed run stops the build, naming the first clip that would show it;
2. plan every panel's shot (all strategies of a gait from one shared camera path) and check
   every clip (render/checks.py): equal panel lengths and start times, the robot inside
   its panel on every frame; the first failing clip stops the build, in one line;
3. render each run's panel once into a raw yuv420p store (render/panels.py), only for
   panels that a clip to be encoded needs;
4. compose and encode every clip of the design and the practice clip that is not already
   on disk unchanged, in every format of `[render] formats`, with its contact sheet
   (cached by a key over its panels, recorded beside the clip and checked by SHA-256);
5. write review/index.html for the researcher, then manifest.json (docs/stimulus-manifest.md)
   atomically, last, so a manifest never names a clip that is not there.
A clip is a list of panels, each a run's key. An attention-check trap (as many as
`[survey.attention] count`, unless its kind is "instructed") is such a clip: a gait's
baseline and one strategy beside a robot whose controller is switched off (the `limp`
gait: a real DART run in which it collapses and lies still); its broken panel is
exempt from the stability and in-panel checks, but its run must have fallen.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import multiprocessing
import os
import shutil
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

import sim
from contracts.manifest import MANIFEST_FILE as MANIFEST
from contracts.manifest import SCHEMA, ClipEntry, FileEntry, ManifestFile
from render.camera import CameraSettings, filming_camera, load_camera
from render.checks import PanelFit, broken_problem, fit_problem, panel_fit, run_problem, timing_problem
from render.clip import Shot, drawn_width, frame_shots, load_motion, plan_shot, view_projections
from render.design import Clip, describe_balance, make_design
from render.framing import LinkBoxes, link_corners
from render.legibility import PanelLegibility, legibility_problem, panel_legibility
from render.meshes import RobotGeometry, robot_geometry
from render.panels import Panel, PanelStore, encode_clip_files, render_panel
from render.playback import link_pose_frames
from render.review import PanelReview, TriadReview, spine_amplitude_deg, write_review
from render.solo import SOLO, solo_clips
from render.source_clips import ClipPanel, SourceClip, SourceKey, check_source_clips
from render.video import CODEC_NAMES, ENCODINGS, Encoding, VideoInfo
from render.visuals import MESH_DIR
from sim.control.model import RobotModel, load_robot
from sim.experiments.batch import check_output_dir, dask_client, run_batch, run_dir_for
from sim.runs.run import LIMP_GAIT, RunConfig
from sim.runs.runlog import META_FILE, TIMESERIES_FILE, RunMeta, read_meta
from spinestudy.errors import SpineStudyError
from spinestudy.files import file_sha256, write_atomic
from spinestudy.sourcehash import source_digest
from spinestudy.study import RenderSettings, StimuliSettings, Study, load_study

RUNS, CLIPS, PANEL_STORES, REVIEW = "runs", "clips", ".panels", "review"
PRACTICE = "practice"
ATTENTION = "attention"  # the triad of every trap clip
PANEL_LETTERS = "LMR"  # a trap's `broken_panel`, as the survey's answers name panels
CLIP_RECORD = ".record.json"  # beside each clip: its key, its files' SHA-256 and its decoded size
COMPILING = "compiling the controller (first run only)…"

log = logging.getLogger(__name__)

RunKey = tuple[str, str]  # (gait, strategy)
PanelKey = tuple[str, RunKey]  # (the gait whose camera path films it, its run): a trap's limp run is filmed per gait


def run_configs(study: Study) -> dict[RunKey, RunConfig]:
    """One run per gait and strategy (the baseline included), at the gait's command."""
    if LIMP_GAIT in study.gaits:
        raise SpineStudyError(
            f"the study's [gaits] name {LIMP_GAIT!r}, the attention checks' robot with its controller switched off; "
            "it is not a gait to film (remove [gaits.limp]; traps are set in [survey.attention])"
        )
    return {
        (gait, strategy): RunConfig.create(
            gait=gait,
            strategy=strategy,
            cmd_vx=command.vx,
            cmd_wz=command.wz,
            duration=study.duration_s,
            arm=study.study.arm,
        )
        for gait, command in study.gaits.items()
        for strategy in (study.baseline, *study.strategies)
    }


@dataclass(frozen=True)
class ClipPlan:
    """A clip to show: its design entry, its id and file stem, and the runs of its panels, left to right."""

    clip: Clip
    clip_id: str
    triad: str
    panels: tuple[RunKey, ...]
    broken: int | None = None  # an attention-check trap: the position of its broken (limp) robot

    @property
    def panel_keys(self) -> list[PanelKey]:
        """Its panels, each filmed from the camera path of the clip's gait."""
        return [(self.clip.gait, key) for key in self.panels]


def clip_plans(study: Study, design: Sequence[Clip]) -> list[ClipPlan]:
    """The practice clip (the first gait's baseline in all three panels, so nothing is compared), then the design."""
    gait = next(iter(study.gaits))
    practice = Clip(gait, (study.baseline, study.baseline), 0, (study.baseline,) * 3)
    plans = [ClipPlan(practice, PRACTICE, PRACTICE, tuple((gait, name) for name in practice.panels))]
    plans += [ClipPlan(c, c.clip_id, c.triad, tuple((c.gait, name) for name in c.panels)) for c in design]
    return plans


def trap_plans(study: Study) -> list[ClipPlan]:
    """The attention-check traps: each a gait's baseline and one strategy beside the limp robot.

    Gaits and strategies take turns; the broken robot's position follows a seeded
    permutation of left, middle and right, so that no position gives it away.
    """
    checks = study.survey.attention
    if checks.kind == "instructed":
        return []
    gaits = list(study.gaits)
    order = np.random.default_rng([study.seed, 15]).permutation(len(PANEL_LETTERS))
    plans = []
    for n in range(checks.count):
        gait, strategy = gaits[n % len(gaits)], study.strategies[n % len(study.strategies)]
        broken = int(order[n % len(order)])
        keys = [(gait, study.baseline), (gait, strategy)]
        keys.insert(broken, (LIMP_GAIT, study.baseline))
        names = tuple(LIMP_GAIT if key[0] == LIMP_GAIT else key[1] for key in keys)
        clip = Clip(gait, (study.baseline, strategy), 0, names)  # type: ignore[arg-type]
        plans.append(ClipPlan(clip, f"trap-{n + 1}-{gait}", ATTENTION, tuple(keys), broken))
    return plans


def solo_plans(study: Study) -> list[ClipPlan]:
    """The single-panel clips of the per-strategy questionnaires (render/solo.py), each a triad's panel alone."""
    return [
        ClipPlan(
            Clip(solo.gait, (solo.strategy, solo.strategy), 0, (solo.strategy,)),  # type: ignore[arg-type]
            solo.clip_id,
            SOLO,
            ((solo.gait, solo.strategy),),
        )
        for solo in solo_clips(study)
    ]


def trap_configs(study: Study, plans: Sequence[ClipPlan]) -> dict[RunKey, RunConfig]:
    """The traps' limp run: the controller switched off for the study's duration."""
    keys = {plan.panels[plan.broken] for plan in plans if plan.broken is not None}
    return {
        key: RunConfig.create(gait=LIMP_GAIT, strategy=key[1], duration=study.duration_s, arm=study.study.arm)
        for key in keys
    }


def _first_clip(plans: Sequence[ClipPlan], key: RunKey) -> str:
    return next(plan.clip_id for plan in plans if key in plan.panels)


def controller_compiled() -> bool:
    """Whether numba holds the simulator's compiled kernels on disk (sim/control/jit.py caches them in each
    module's __pycache__, or under NUMBA_CACHE_DIR); without them the first run compiles for minutes."""
    roots = [Path(sim.__file__).parent]
    if os.environ.get("NUMBA_CACHE_DIR"):
        roots.append(Path(os.environ["NUMBA_CACHE_DIR"]))
    return any(next(root.rglob("*.nbi"), None) is not None for root in roots if root.is_dir())


def simulate_runs(
    study: Study,
    plans: Sequence[ClipPlan],
    out: Path,
    scheduler: str | None,
    workers: int | None,
    say: Callable[[str], object] = log.info,
) -> tuple[dict[RunKey, Path], dict[RunKey, RunMeta]]:
    """Run directories and metadata of every (gait, strategy); stops on the first failed or unstable run
    (or, for a trap's broken robot, the first that did not fall). Says once if the controller compiles first."""
    configs = {**run_configs(study), **trap_configs(study, plans)}
    if not controller_compiled() and any(read_meta(run_dir_for(c, out / RUNS)) is None for c in configs.values()):
        say(COMPILING)
    report = run_batch(list(configs.values()), out / RUNS, scheduler, workers, desc="simulate")
    metas: dict[RunKey, RunMeta] = {}
    for key, outcome in zip(configs, report.outcomes, strict=True):
        where = f"clip {_first_clip(plans, key)}: run {key[0]}/{key[1]} ({outcome.run_dir})"
        if outcome.meta is None:
            raise SpineStudyError(f"{where} failed: {outcome.error}; no clips were made")
        problem = broken_problem(outcome.meta) if key[0] == LIMP_GAIT else run_problem(outcome.meta)
        if problem:
            raise SpineStudyError(f"{where} {problem}; no clips were made")
        metas[key] = outcome.meta
    runs = {key: outcome.run_dir for key, outcome in zip(configs, report.outcomes, strict=True)}
    return runs, metas


def _digest(payload: object) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def _run_contents(run_dir: Path) -> str:
    return _digest([file_sha256(run_dir / META_FILE), file_sha256(run_dir / TIMESERIES_FILE)])


@functools.cache
def render_source_digest() -> str:
    """The render code's version: a hash of the render package's Python source and shaders, and of the
    robot's visual meshes and materials (sim/robot/meshes), so changed drawing code never reuses a
    cached panel or clip. Cached: the source does not change while a process runs."""
    return _digest([source_digest(Path(__file__).parent, ("*.py", "shaders/*")), source_digest(MESH_DIR, ("*",))])


def _render_dict(settings: RenderSettings) -> dict[str, Any]:
    keys = ("width", "height", "fps", "panel_width", "robot_look", "supersample")
    return {key: getattr(settings, key) for key in keys}


@dataclass(frozen=True)
class PanelPlan:
    """A run's panel: its shot, its cache key, how it fits the panel and how large the robot and its spine look."""

    key: str
    shot: Shot
    fit: PanelFit
    legibility: PanelLegibility

    @property
    def frames(self) -> int:
        return self.shot.frames

    def job(
        self, settings: RenderSettings, camera: CameraSettings, store: PanelStore
    ) -> tuple[Callable[..., Any], tuple[Any, ...]]:
        return render_panel, (self.shot, settings, camera, store)


def _filmed_like(shot: Shot, camera_shot: Shot) -> Shot:
    """`shot`'s robot filmed from `camera_shot`'s camera path (held at its last frame if `shot` is longer)."""
    count = min(shot.frames, camera_shot.frames)
    pad = shot.frames - count
    return replace(
        shot,
        eye=camera_shot.eye,
        targets=np.vstack([camera_shot.targets[:count], np.repeat(camera_shot.targets[-1:], pad, axis=0)]),
        fov_deg=np.concatenate([camera_shot.fov_deg[:count], np.repeat(camera_shot.fov_deg[-1:], pad)]),
    )


@dataclass(frozen=True)
class _Filming:
    """What planning a panel needs besides its shot: the robot, its drawn geometry and the settings."""

    model: RobotModel
    geometry: RobotGeometry
    boxes: LinkBoxes
    settings: RenderSettings
    camera: CameraSettings

    def plan(self, shot: Shot, key: str) -> PanelPlan:
        names, width, height = self.geometry.link_names, drawn_width(self.settings, True), self.settings.height
        poses = link_pose_frames(self.model, names, shot.motion)
        straight = link_pose_frames(self.model, names, shot.motion, spine=False)
        fit = panel_fit(self.model, names, self.boxes, shot, self.settings, self.camera, poses)
        figures = panel_legibility(
            view_projections(shot, self.settings, self.camera, width),
            poses,
            straight,
            shot.motion.t,
            self.geometry,
            self.boxes,
            width,
            height,
        )
        return PanelPlan(key, shot, fit, figures)


def plan_panels(
    study: Study, runs: dict[RunKey, Path], camera: CameraSettings, plans: Sequence[ClipPlan] = ()
) -> dict[PanelKey, PanelPlan]:
    """Every panel's shot, its fit in the panel and its legibility. A gait's runs share one camera path
    (`frame_shots`); a trap's limp run, among `plans`, is filmed from the camera path of the trap's gait.

    A panel's key covers everything its pixels depend on: its run's contents, the
    gait's runs (they set the camera path), the render settings, the camera and the
    render code (`render_source_digest`).
    """
    model = load_robot()
    geometry = robot_geometry(model, study.render.robot_look)
    filming = _Filming(model, geometry, link_corners(geometry), study.render, camera)
    contents = {key: _run_contents(path) for key, path in runs.items()}
    extra = [key for plan in plans for key in plan.panel_keys if key[1][0] != key[0]]
    panels: dict[PanelKey, PanelPlan] = {}
    for gait in dict.fromkeys(key[0] for key in runs if key[0] != LIMP_GAIT):
        keys = [key for key in runs if key[0] == gait]
        shots = frame_shots(
            [plan_shot(load_motion(runs[key]), study.render.fps, camera) for key in keys],
            model,
            geometry.link_names,
            filming.boxes,
            study.render,
            camera,
        )
        filmed = dict(zip(keys, shots, strict=True))
        for other in dict.fromkeys(run for filming_gait, run in extra if filming_gait == gait):
            filmed[other] = _filmed_like(plan_shot(load_motion(runs[other]), study.render.fps, camera), shots[0])
        for key, shot in filmed.items():
            payload = {
                "run": contents[key],
                "gait_runs": sorted(contents[k] for k in keys),
                "render": _render_dict(study.render),
                "camera": camera.to_dict(),
                "code": render_source_digest(),
            }
            panels[gait, key] = filming.plan(shot, _digest(payload))
    return panels


def check_clips(plans: Sequence[ClipPlan], panels: dict[PanelKey, PanelPlan], study: Study) -> None:
    """The first clip whose panels would not play in step, lose the robot or show it or its spine too small
    for the `[render]` thresholds stops the build, in one line."""
    for plan in plans:
        names = plan.clip.panels
        shown = [panels[key] for key in plan.panel_keys]
        baseline = [position for position, name in enumerate(names) if name == study.baseline]
        problem = (
            timing_problem(names, [panel.shot for panel in shown])
            or fit_problem(names, [panel.fit for panel in shown], plan.broken)
            or legibility_problem(names, [panel.legibility for panel in shown], study.render, baseline, plan.broken)
        )
        if problem:
            raise SpineStudyError(f"clip {plan.clip_id}: {problem}; no clips were made")


def _single_threaded_gl() -> None:
    """One llvmpipe thread per worker process: the pool already uses every core."""
    os.environ["LP_NUM_THREADS"] = "1"


def _on_worker(function: Callable[..., Any], *arguments: Any) -> Any:
    """A Dask task: the job, with one llvmpipe thread as in the local pool (a worker runs a job per core)."""
    _single_threaded_gl()
    return function(*arguments)


def run_parallel(
    jobs: Sequence[tuple[Callable[..., Any], tuple[Any, ...]]],
    workers: int,
    desc: str,
    unit: str,
    scheduler: str | None = None,
) -> list[Any]:
    """Results of independent jobs, in job order, run in a local process pool or, given a scheduler's
    address, on that Dask cluster (its workers must see `out` at the same path); the first error stops the stage."""
    if not jobs:
        return []
    if scheduler:
        return _on_cluster(jobs, scheduler, desc, unit)
    context = multiprocessing.get_context("spawn")  # no GL or Dask state inherited by a fork
    with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=context, initializer=_single_threaded_gl) as pool:
        futures = [pool.submit(function, *arguments) for function, arguments in jobs]
        with tqdm(total=len(futures), desc=desc, unit=unit) as bar:
            for future in as_completed(futures):
                try:
                    future.result()
                except BaseException:
                    for pending in futures:
                        pending.cancel()
                    raise
                bar.update()
    return [future.result() for future in futures]


def _on_cluster(
    jobs: Sequence[tuple[Callable[..., Any], tuple[Any, ...]]], scheduler: str, desc: str, unit: str
) -> list[Any]:
    from distributed import as_completed as completed

    with dask_client(scheduler, None) as client:
        futures = [client.submit(_on_worker, function, *arguments, pure=False) for function, arguments in jobs]
        try:
            with tqdm(total=len(futures), desc=desc, unit=unit) as bar:
                for future in completed(futures):
                    future.result()
                    bar.update()
            return [future.result() for future in futures]
        finally:
            client.cancel(futures)


@dataclass(frozen=True)
class ClipFiles:
    """What was written for a clip: one file per format, its contact sheet, its decoded size."""

    files: dict[str, tuple[Path, str]]  # format -> (path, SHA-256)
    sheet: Path
    video: VideoInfo


def _clip_paths(out: Path, clip_id: str, formats: Sequence[str]) -> tuple[dict[str, Path], Path]:
    return {name: out / CLIPS / f"{clip_id}.{name}" for name in formats}, out / REVIEW / "sheets" / f"{clip_id}.jpg"


def _record_path(out: Path, clip_id: str) -> Path:
    return out / CLIPS / f"{clip_id}{CLIP_RECORD}"


def _clip_key(panel_keys: Sequence[str], settings: RenderSettings, encodings: Mapping[str, Encoding]) -> str:
    """Digest of everything a clip's files depend on: its panels in order (their keys cover the render
    code, composing and encoding included), the formats and their encoders."""
    encoders = {name: {**asdict(encodings[name])} for name in settings.formats}
    return _digest({"panels": list(panel_keys), "formats": encoders, "fps": settings.fps})


def _encode_and_record(
    stores: list[PanelStore],
    paths: dict[str, Path],
    sheet: Path,
    fps: int,
    record: Path,
    key: str,
    encodings: Mapping[str, Encoding],
) -> None:
    """A worker's job: compose and encode the clip, then record its key and hashes beside it."""
    info = encode_clip_files(stores, paths, fps, sheet, encodings)
    body = {"key": key, "sha256": {name: file_sha256(path) for name, path in paths.items()}, "video": asdict(info)}
    write_atomic(record, lambda partial: partial.write_text(json.dumps(body) + "\n", encoding="utf-8"))


def _reusable(out: Path, clip_id: str, key: str, formats: Sequence[str]) -> ClipFiles | None:
    """What a clip made earlier from the same inputs recorded, if its files are still the ones it wrote."""
    paths, sheet = _clip_paths(out, clip_id, formats)
    try:
        record = json.loads(_record_path(out, clip_id).read_text(encoding="utf-8"))
        if record["key"] != key or not sheet.is_file():
            return None
        files = {}
        for name, path in paths.items():
            if not path.is_file() or file_sha256(path) != record["sha256"][name]:
                return None
            files[name] = (path, record["sha256"][name])
        return ClipFiles(files, sheet, VideoInfo(**record["video"]))
    except (OSError, ValueError, KeyError, TypeError):  # no record, or one this version cannot read: encode again
        return None


def clip_keys(
    study: Study,
    plans: Sequence[ClipPlan],
    panels: Mapping[PanelKey, Panel],
    encodings: Mapping[str, Encoding] = ENCODINGS,
) -> list[str]:
    return [_clip_key([panels[k].key for k in plan.panel_keys], study.render, encodings) for plan in plans]


def render_stores(
    study: Study,
    needed: Sequence[PanelKey],
    panels: Mapping[PanelKey, Panel],
    out: Path,
    camera: CameraSettings,
    workers: int,
    scheduler: str | None = None,
) -> dict[PanelKey, PanelStore]:
    """Draw the needed runs' panels into raw stores under out/.panels (the caller removes them)."""
    width = study.render.panel_width or study.render.width
    stores = {
        k: PanelStore(out / PANEL_STORES / f"{panels[k].key}.yuv", panels[k].frames, width, study.render.height)
        for k in needed
    }
    jobs = [panels[k].job(study.render, camera, stores[k]) for k in needed]
    run_parallel(jobs, workers, "render", "panel", scheduler)
    return stores


def encode_clips(
    study: Study,
    chosen: Sequence[tuple[ClipPlan, str]],
    stores: dict[PanelKey, PanelStore],
    out: Path,
    workers: int,
    scheduler: str | None = None,
    encodings: Mapping[str, Encoding] = ENCODINGS,
) -> None:
    """Compose and encode the chosen (clip, key) pairs in every format, each recorded beside its files."""
    jobs = []
    for plan, key in chosen:
        paths, sheet = _clip_paths(out, plan.clip_id, study.render.formats)
        clip_stores = [stores[k] for k in plan.panel_keys]
        record = _record_path(out, plan.clip_id)
        jobs.append((_encode_and_record, (clip_stores, paths, sheet, study.render.fps, record, key, encodings)))
    run_parallel(jobs, workers, "encode", "clip", scheduler)


def make_clips(
    study: Study,
    plans: Sequence[ClipPlan],
    panels: Mapping[PanelKey, Panel],
    out: Path,
    camera: CameraSettings,
    workers: int,
    scheduler: str | None = None,
    encodings: Mapping[str, Encoding] = ENCODINGS,
) -> list[ClipFiles]:
    """Every clip's files, rendering only the panels and encoding only the clips whose record is missing or stale."""
    formats = study.render.formats
    keys = clip_keys(study, plans, panels, encodings)
    stale = [
        (plan, key) for plan, key in zip(plans, keys, strict=True) if _reusable(out, plan.clip_id, key, formats) is None
    ]
    log.info("clips: %d to make, %d unchanged and reused", len(stale), len(plans) - len(stale))
    if stale:
        try:
            needed = sorted({k for plan, _ in stale for k in plan.panel_keys})
            stores = render_stores(study, needed, panels, out, camera, workers, scheduler)
            encode_clips(study, stale, stores, out, workers, scheduler, encodings)
        finally:
            shutil.rmtree(out / PANEL_STORES, ignore_errors=True)  # about 55 MB per run: not worth keeping
    made = [_reusable(out, plan.clip_id, key, formats) for plan, key in zip(plans, keys, strict=True)]
    if any(files is None for files in made):
        raise SpineStudyError(f"a clip in {out / CLIPS} changed while it was written; run `spinestudy stimuli` again")
    return [files for files in made if files is not None]


def encoded_entry(
    plan: ClipPlan, files: ClipFiles, out: Path, study: Study, start_s: float, **provenance: Any
) -> ClipEntry:
    """A clip's manifest entry as encoded, whichever path drew its panels: what it shows, its files and size,
    and the `provenance` its path gives (runs, checks, visibility; or the outside clips)."""
    formats = study.render.formats
    listed = {
        name: FileEntry(file=path.relative_to(out).as_posix(), sha256=sha256, codec=CODEC_NAMES[name])
        for name, (path, sha256) in files.files.items()
    }
    trap = {} if plan.broken is None else {"broken_panel": PANEL_LETTERS[plan.broken]}
    return ClipEntry(
        clip_id=plan.clip_id,
        gait=plan.clip.gait,
        triad=plan.triad,
        variant=plan.clip.variant,
        panels=tuple(plan.clip.panels),
        file=listed[formats[0]].file,
        sha256=listed[formats[0]].sha256,
        files=listed,
        duration_s=files.video.duration_s,
        frames=files.video.frames,
        start_s=start_s,
        width=files.video.width,
        height=files.video.height,
        fps=files.video.fps,
        render=_render_dict(study.render),
        sheet=files.sheet.relative_to(out).as_posix(),
        **trap,
        **provenance,
    )


def clip_entry(
    plan: ClipPlan,
    files: ClipFiles,
    runs: dict[RunKey, Path],
    panels: dict[PanelKey, PanelPlan],
    out: Path,
    study: Study,
) -> ClipEntry:
    """A simulated clip's manifest entry: its runs, the checks it passed and what a participant can see."""
    shots = [panels[k] for k in plan.panel_keys]
    checked = [shot for position, shot in enumerate(shots) if position != plan.broken]
    return encoded_entry(
        plan,
        files,
        out,
        study,
        shots[0].shot.start_s,
        runs=[runs[k].relative_to(out).as_posix() for k in plan.panels],
        checks={
            "stable": True,
            "panels_in_step": True,
            "in_panel_margin_px": round(min(p.fit.margin_px for p in checked), 1),
        },
        visibility=[  # the broken robot lies where it fell while the camera moves on: not measured
            None if position == plan.broken else panel.legibility.to_dict() for position, panel in enumerate(shots)
        ],
    )


def _run_review(metas: dict[RunKey, RunMeta], panels: dict[PanelKey, PanelPlan]) -> Callable[[PanelKey], PanelReview]:
    """A simulated panel's figures for the review page: its run's CoT, spine and stability, its fit on screen."""

    def review(panel_key: PanelKey) -> PanelReview:
        gait, key = panel_key
        return PanelReview(
            strategy=LIMP_GAIT if key[0] == LIMP_GAIT else key[1],
            cot=metas[key].cot,
            spine_amplitude_deg=spine_amplitude_deg(panels[gait, key].shot.motion, metas[key].steady_start),
            stability=run_problem(metas[key]) or "stable",
            fit=panels[gait, key].fit.describe(),
            legibility="not measured: it lies where it fell"
            if key[0] == LIMP_GAIT
            else panels[gait, key].legibility.describe(),
        )

    return review


def _reviews(
    plans: Sequence[ClipPlan], entries: Sequence[ClipEntry], review: Callable[[PanelKey], PanelReview]
) -> list[TriadReview]:
    """One row per triad (and the practice clip): its first variant's sheet and clip, its strategies' figures."""
    rows: dict[str, TriadReview] = {}
    for plan, entry in zip(plans, entries, strict=True):
        row = plan.triad if plan.broken is None and plan.triad != SOLO else plan.clip_id
        if row in rows:
            rows[row].variants.append(entry)
            continue
        reviews = [review(key) for key in dict.fromkeys(plan.panel_keys)]
        rows[row] = TriadReview(row, plan.clip.gait, reviews, [entry], entry.broken_panel)
    return list(rows.values())


def write_manifest(out: Path, manifest: ManifestFile) -> Path:
    path = out / MANIFEST
    text = json.dumps(manifest.to_json(), indent=2) + "\n"
    write_atomic(path, lambda partial: partial.write_text(text, encoding="utf-8"))
    return path


def build_stimuli(
    study: Study,
    out: Path,
    camera: CameraSettings,
    workers: int | None = None,
    scheduler: str | None = None,
    say: Callable[[str], object] = log.info,
    encodings: Mapping[str, Encoding] = ENCODINGS,
) -> ManifestFile:
    """The whole stage; returns the manifest it wrote. The simulations, the panels and the clips run on the
    Dask cluster at `scheduler`; without one, on a LocalCluster and a local process pool of `workers`."""
    out = Path(out).absolute()
    check_output_dir(out)
    workers = workers or os.cpu_count() or 1
    plans = clip_plans(study, make_design(study)) + trap_plans(study) + solo_plans(study)
    runs, metas = simulate_runs(study, plans, out, scheduler, workers, say)
    panels = plan_panels(study, runs, camera, plans)
    check_clips(plans, panels, study)
    made = make_clips(study, plans, panels, out, camera, workers, scheduler, encodings)
    entries = [clip_entry(plan, files, runs, panels, out, study) for plan, files in zip(plans, made, strict=True)]
    write_review(out / REVIEW / "index.html", study, _reviews(plans, entries, _run_review(metas, panels)), out)
    return _write_manifest(out, study, plans, entries, {**_render_dict(study.render), "camera": camera.to_dict()})


def clip_panels(study: Study, clips: Mapping[SourceKey, SourceClip]) -> dict[PanelKey, ClipPanel]:
    """Every outside clip as its gait's panel; its key covers the clip's contents, the panel's size and rate,
    the study's duration and the render code, as a simulated panel's does."""
    frames = round(study.duration_s * study.render.fps)
    size = {"width": study.render.panel_width or study.render.width, "height": study.render.height}
    return {
        (gait, (gait, condition)): ClipPanel(
            _digest(
                {"clip": clip.sha256, **size, "fps": study.render.fps, "frames": frames, "code": render_source_digest()}
            ),
            clip,
            frames,
        )
        for (gait, condition), clip in clips.items()
    }


def build_from_clips(
    study: Study,
    clips_dir: Path,
    out: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    say: Callable[[str], object] = log.info,
    encodings: Mapping[str, Encoding] = ENCODINGS,
) -> ManifestFile:
    """The stage from the researcher's own clips instead of simulated runs (render/source_clips.py): every
    clip checked first, then the same design, panels, encoding, review page and manifest."""
    out = Path(out).absolute()
    study = study.model_copy(update={"stimuli": StimuliSettings(source="clips", clips=str(clips_dir))})
    clips = check_source_clips(study, Path(clips_dir), say)
    check_output_dir(out)
    plans = clip_plans(study, make_design(study)) + solo_plans(study)
    panels = clip_panels(study, clips)
    made = make_clips(study, plans, panels, out, CameraSettings(), workers or os.cpu_count() or 1, scheduler, encodings)
    entries = [
        encoded_entry(
            plan,
            files,
            out,
            study,
            0.0,
            sources=[panels[key].clip.provenance() for key in plan.panel_keys],
            checks={"sources_checked": True, "panels_in_step": True},
        )
        for plan, files in zip(plans, made, strict=True)
    ]
    write_review(out / REVIEW / "index.html", study, _reviews(plans, entries, lambda key: panels[key].review()), out)
    return _write_manifest(out, study, plans, entries, _render_dict(study.render))


def _write_manifest(
    out: Path, study: Study, plans: Sequence[ClipPlan], entries: Sequence[ClipEntry], render: dict[str, Any]
) -> ManifestFile:
    """manifest.json, written last: the practice clip first among `entries`, the traps among them by `plans`."""
    manifest = ManifestFile(
        schema_=SCHEMA,
        source=study.stimuli.source,
        study=study.name,
        seed=study.seed,
        baseline=study.baseline,
        strategies=tuple(study.strategies),
        variants=study.variants,
        formats=tuple(study.render.formats),
        render=render,
        review=f"{REVIEW}/index.html",
        practice=entries[0],
        clips=tuple(
            entry
            for plan, entry in zip(plans[1:], entries[1:], strict=True)
            if plan.broken is None and plan.triad != SOLO
        ),
        attention=tuple(entry for plan, entry in zip(plans, entries, strict=True) if plan.broken is not None),
        solo=tuple(entry for plan, entry in zip(plans, entries, strict=True) if plan.triad == SOLO),
    )
    write_manifest(out, manifest)
    return manifest


@dataclass(frozen=True)
class StimuliResult:
    """What `make_stimuli` built: the manifest, the review page, the clips' count and formats."""

    manifest: Path
    review: Path
    clips: int  # besides the practice clip and the traps
    traps: int  # attention-check trap clips
    formats: tuple[str, ...]
    solo: int = 0  # single-robot clips of the per-strategy questionnaires

    def lines(self) -> list[str]:
        """What a command prints of the build."""
        traps = f", {self.traps} attention-check traps" if self.traps else ""
        solo = f", {self.solo} single-robot clips" if self.solo else ""
        return [
            f"wrote {self.manifest}: {self.clips} clips{traps}{solo} and a practice clip, in {', '.join(self.formats)}",
            f"review them before fielding: {self.review}",
        ]


def make_stimuli(
    study_file: Path,
    out: Path,
    camera_file: Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    say: Callable[[str], object] = log.info,
    clips_dir: Path | None = None,
) -> StimuliResult:
    """The stage from files: the study (and camera) TOML in, every clip, the review page and the manifest out.

    The panels are the study's simulated runs, or the outside clips of `clips_dir` (else of the study's
    `[stimuli] clips` when its source is "clips"). `say` gets the design's position balance, one line each,
    before the long build starts.
    """
    study = load_study(study_file)
    clips_dir = clips_dir or study.clips_dir(study_file)
    camera = filming_camera(load_camera(camera_file) if camera_file else CameraSettings(), study.study.arm)
    for line in describe_balance(make_design(study)):
        say(line)
    if clips_dir is not None:
        manifest = build_from_clips(study, clips_dir, out, workers, scheduler, say)
    else:
        manifest = build_stimuli(study, out, camera, workers, scheduler, say)
    return StimuliResult(
        out / MANIFEST,
        out / REVIEW / "index.html",
        len(manifest.clips),
        len(manifest.attention),
        manifest.formats,
        len(manifest.solo),
    )
