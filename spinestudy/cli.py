"""The `spinestudy` command: one subcommand per pipeline stage.

Stages register here by import path and their one-line help, so `spinestudy --help`
lists them without importing any, and a stage's imports (dartpy, OpenGL, Flask,
SciPy) load only when that stage's command is asked for.
"""

from __future__ import annotations

import importlib
import logging
import sys
from typing import NamedTuple

import click

from spinestudy import __version__
from spinestudy.errors import SpineStudyError

log = logging.getLogger("spinestudy")

# loggers whose INFO lines a user sees: ours, and the development server's request log (participants arriving);
# other libraries' (alembic, httpx, distributed) only with --verbose
SHOWN_LOGGERS = ("spinestudy", "contracts", "sim", "render", "survey_app", "analysis", "werkzeug")


class Stage(NamedTuple):
    """Where a subcommand's click command lives ("module:attribute") and the line `--help` lists it with."""

    target: str
    summary: str


STAGES: dict[str, Stage] = {
    "survey": Stage("survey_app.cli:survey", "Run the web survey, export its responses, simulate participants."),
    "splice": Stage(
        "render.cli:splice", "Put three clips side by side, left to right in the given order, with no labels."
    ),
    "render": Stage("render.cli:render", "Film one run log as a VP9 WebM clip, the camera tracking the robot."),
    "film-runs": Stage(
        "render.cli:film_runs",
        "Film each run of the study into a plain MP4 and list them in clips.csv, for `stimuli --from-clips`.",
    ),
    "stimuli": Stage(
        "render.cli:stimuli",
        "Simulate, check, render and encode every clip of the study; write its review page and manifest.",
    ),
    "analyse": Stage(
        "spinestudy.commands:analyse",
        "Score naturalness, test H1-H4 and write tables, plots and report.html (docs/analysis.md).",
    ),
    "power": Stage(
        "analysis.cli:power",
        "Participants needed to detect a naturalness difference at 80 % power, by simulated studies "
        "(docs/analysis.md).",
    ),
    "simulate": Stage(
        "sim.cli:simulate_command",
        "Simulate one run in DART and write OUT/meta.json and OUT/timeseries.csv (docs/run-log.md).",
    ),
    "sweep": Stage(
        "sim.cli:sweep_command", "Sweep speed commands for the spine strategies and plot cost of transport."
    ),
    "search": Stage(
        "sim.cli:search_command",
        "Search a strategy's parameters with the paper's cost function (resumable: rerun the same command).",
    ),
    "init": Stage(
        "spinestudy.commands:init",
        "Write a study folder (study.toml, preferences.toml) to run the study from, anywhere.",
    ),
    "docs": Stage(
        "spinestudy.commands:docs",
        "Print one of the documentation pages shipped with the package (without NAME: list them).",
    ),
    "run": Stage(
        "spinestudy.commands:run",
        "Build the stimuli, serve the survey until Ctrl-C; with --demo, also simulate, analyse and report.",
    ),
}


class StageGroup(click.Group):
    """A click group that imports stages lazily and turns errors into one line."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(STAGES)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        stage = STAGES.get(cmd_name)
        if stage is None:
            return None
        module_name, attribute = stage.target.split(":")
        command: click.Command = getattr(importlib.import_module(module_name), attribute)
        return command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """The subcommands with their registered summaries: listing them imports none of them."""
        width = formatter.width - 6 - max(len(name) for name in STAGES)
        rows = [
            (name, click.Command(name, help=STAGES[name].summary).get_short_help_str(width)) for name in sorted(STAGES)
        ]
        with formatter.section("Commands"):
            formatter.write_dl(rows)

    def invoke(self, ctx: click.Context) -> object:
        try:
            return super().invoke(ctx)
        except SpineStudyError as err:
            raise click.ClickException(str(err)) from err
        except (click.ClickException, click.exceptions.Exit, click.Abort):
            raise
        except Exception as err:  # a bug: say so in one line, keep the traceback for --verbose
            log.debug("unexpected error", exc_info=True)
            raise click.ClickException(
                f"unexpected {type(err).__name__}: {err} (rerun with --verbose for the traceback)"
            ) from err


def own_or_warning(record: logging.LogRecord) -> bool:
    """Whether a log line reaches a user who did not ask for --verbose: ours from INFO, a library's from WARNING."""
    return record.levelno >= logging.WARNING or record.name.split(".")[0] in SHOWN_LOGGERS


@click.group(cls=StageGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="spinestudy")
@click.option("-v", "--verbose", is_flag=True, help="Log debug messages (every library's too) and show tracebacks.")
def cli(verbose: bool) -> None:
    """Simulate spine strategies, render stimuli, run the survey and analyse the votes.

    The pipeline is sim -> render -> survey -> analysis; files on disk connect
    the stages (see docs/).
    """
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    if not verbose:
        handler.addFilter(own_or_warning)
    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO, handlers=[handler])


def main() -> None:
    cli(prog_name="spinestudy")
