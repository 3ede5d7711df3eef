"""The `spinestudy` command: one subcommand per pipeline stage.

Stages register here by import path, so `spinestudy --help` stays fast and a
stage's heavy imports (dartpy, OpenGL, Flask) load only when it runs.
"""

from __future__ import annotations

import importlib
import logging
import sys

import click

from spinestudy import __version__
from spinestudy.errors import SpineStudyError

log = logging.getLogger("spinestudy")

# subcommand name -> "module:attribute" of its click command
STAGES: dict[str, str] = {
    "survey": "survey_app.cli:survey",
    "splice": "render.cli:splice",
    "render": "render.cli:render",
    "stimuli": "render.cli:stimuli",
    "analyse": "spinestudy.commands:analyse",
    "power": "analysis.cli:power",
    "simulate": "sim.cli:simulate_command",
    "sweep": "sim.cli:sweep_command",
    "search": "sim.cli:search_command",
    "init": "spinestudy.commands:init",
    "docs": "spinestudy.commands:docs",
    "run": "spinestudy.commands:run",
}


class StageGroup(click.Group):
    """A click group that imports stages lazily and turns errors into one line."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(STAGES)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        target = STAGES.get(cmd_name)
        if target is None:
            return None
        module_name, attribute = target.split(":")
        command: click.Command = getattr(importlib.import_module(module_name), attribute)
        return command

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


@click.group(cls=StageGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="spinestudy")
@click.option("-v", "--verbose", is_flag=True, help="Log debug messages and show tracebacks.")
def cli(verbose: bool) -> None:
    """Simulate spine strategies, render stimuli, run the survey and analyse the votes.

    The pipeline is sim -> render -> survey -> analysis; files on disk connect
    the stages (see docs/).
    """
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )


def main() -> None:
    cli(prog_name="spinestudy")
