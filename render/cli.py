"""The render stage's commands: `spinestudy render`, `splice` and `stimuli` (the library stays free of click).

The renderer is imported inside each command, so that `--help` answers without loading OpenGL or the simulator.
"""

from __future__ import annotations

from pathlib import Path

import click

from spinestudy.constants import STIMULI_ENV
from spinestudy.options import study_option
from spinestudy.study import RenderSettings

DEFAULT_OUT = Path("data/stimuli")
camera_option = click.option(
    "--camera", "camera_file", type=click.Path(dir_okay=False, path_type=Path), help="TOML file with a [camera] table."
)


@click.command("render")
@click.argument("run_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--out", required=True, type=click.Path(dir_okay=False, path_type=Path), help="WebM clip to write.")
@click.option("--fps", default=RenderSettings().fps, show_default=True, type=click.IntRange(1, 240))
@click.option("--width", default=RenderSettings().width, show_default=True, type=click.IntRange(16, 4096))
@click.option("--height", default=RenderSettings().height, show_default=True, type=click.IntRange(16, 4096))
@click.option(
    "--look",
    type=click.Choice(["meshes", "boxes"]),
    default="meshes",
    show_default=True,
    help="ESTER's meshes or the collision boxes.",
)
@camera_option
def render(run_dir: Path, out: Path, fps: int, width: int, height: int, look: str, camera_file: Path | None) -> None:
    """Film one run log as a VP9 WebM clip, the camera tracking the robot."""
    from render.camera import CameraSettings, load_camera
    from render.clip import render_run

    camera = load_camera(camera_file) if camera_file else CameraSettings()
    settings = RenderSettings(width=width, height=height, fps=fps, robot_look=look)
    info = render_run(run_dir, out, settings, camera)
    click.echo(f"wrote {out}: {info.width}x{info.height}, {info.frames} frames at {info.fps} fps")


@click.command("splice")
@click.argument("clips", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "--out", required=True, type=click.Path(dir_okay=False, path_type=Path), help="Spliced WebM clip to write."
)
@click.option(
    "--panel-width", default=RenderSettings().panel_width, show_default=True, help="Central columns kept per panel."
)
@click.option("--full-width", is_flag=True, help="Keep every panel's full width (same as --panel-width 0).")
def splice(clips: tuple[Path, ...], out: Path, panel_width: int, full_width: bool) -> None:
    """Put three clips side by side, left to right in the given order, with no labels."""
    from render.splice import splice_clips

    info = splice_clips(clips, out, 0 if full_width else panel_width)
    click.echo(f"wrote {out}: {info.width}x{info.height}, {info.frames} frames at {info.fps} fps")


@click.command("stimuli")
@study_option
@click.option(
    "--out",
    default=DEFAULT_OUT,
    show_default=True,
    envvar=STIMULI_ENV,
    show_envvar=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="The stimuli folder to write (manifest.json, clips/, review/); the survey's SPINESTUDY_STIMULI.",
)
@camera_option
@click.option(
    "--workers",
    type=click.IntRange(1, 64),
    help="Processes for simulating, rendering and encoding (default: all cores).",
)
@click.option(
    "--scheduler",
    help="Dask scheduler address to simulate, render and encode on; its workers must see --out at the same path "
    "(default: a local cluster for the simulations, a local process pool for the rest).",
)
@click.option(
    "--from-clips",
    "clips_dir",
    type=click.Path(file_okay=False, path_type=Path),
    help="Build from the researcher's own clips in DIR (DIR/clips.csv: condition,gait,file[,cot]) instead of "
    'simulating; the same as [stimuli] source = "clips" (docs/study-config.md).',
)
def stimuli(
    study_file: Path,
    out: Path,
    camera_file: Path | None,
    workers: int | None,
    scheduler: str | None,
    clips_dir: Path | None,
) -> None:
    """Simulate, check, render and encode every clip of the study; write its review page and manifest."""
    from render.stimuli import make_stimuli

    built = make_stimuli(study_file, out, camera_file, workers, scheduler, say=click.echo, clips_dir=clips_dir)
    for line in built.lines():
        click.echo(line)


@click.command("film-runs")
@study_option
@click.option(
    "--out",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="The folder to write: GAIT-STRATEGY.mp4 per run, clips.csv, and the runs' cache (runs/).",
)
@camera_option
@click.option(
    "--workers", type=click.IntRange(1, 64), help="Processes for simulating and filming (default: all cores)."
)
def film_runs(study_file: Path, out: Path, camera_file: Path | None, workers: int | None) -> None:
    """Film each run of the study into a plain MP4 and list them in clips.csv, for `stimuli --from-clips`."""
    from render.camera import CameraSettings, filming_camera, load_camera
    from render.run_films import film_runs as film
    from spinestudy.study import load_study

    study = load_study(study_file)
    camera = filming_camera(load_camera(camera_file) if camera_file else CameraSettings(), study.study.arm)
    table = film(study, out, camera, workers, say=click.echo)
    click.echo(f"wrote {table} and its clips; build the study from them: spinestudy stimuli --from-clips {out}")
