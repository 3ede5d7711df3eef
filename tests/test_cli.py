"""The CLI's contract with a user: help, version, and one-line errors."""

import json
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from spinestudy import __version__
from spinestudy.cli import STAGES, cli


def test_version_is_printed() -> None:
    result = CliRunner().invoke(cli, ["--version"])
    assert result.exit_code == 0
    assert __version__ in result.output


def test_help_lists_the_pipeline() -> None:
    result = CliRunner().invoke(cli, ["--help"])
    assert result.exit_code == 0
    assert "sim -> render -> survey -> analysis" in result.output


def test_unknown_option_is_one_clear_error_without_traceback() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "spinestudy", "--no-such-option"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert "No such option '--no-such-option'" in proc.stderr
    assert "Traceback" not in proc.stderr


# what a stage loads only once its command runs: `--help` answers without any of them
HEAVY_MODULES = (
    "numpy", "scipy", "pandas", "matplotlib", "dartpy", "numba", "OpenGL", "cv2", "av",
    "sqlalchemy", "flask", "distributed", "dask",
)  # fmt: skip
EVERY_HELP = """
import json, sys
from click.testing import CliRunner
from spinestudy.cli import STAGES, cli

runner = CliRunner()
helps = [[name] for name in STAGES]
helps += [[name, sub] for name in STAGES for sub in getattr(cli.get_command(None, name), "commands", {})]
for words in [[], *helps]:
    result = runner.invoke(cli, [*words, "--help"])
    assert result.exit_code == 0 and "Usage: " in result.output, (words, result.output)
print(json.dumps({"helps": len(helps) + 1, "modules": sorted({name.split(".")[0] for name in sys.modules})}))
"""


def test_every_help_answers_without_loading_a_stage() -> None:
    proc = subprocess.run([sys.executable, "-c", EVERY_HELP], capture_output=True, text=True, check=True)
    shown = json.loads(proc.stdout)
    assert shown["helps"] >= 1 + len(STAGES) + 8  # the top, each stage, the survey's eight subcommands
    assert not set(HEAVY_MODULES) & set(shown["modules"])


def test_the_listed_summaries_are_the_commands_own() -> None:
    for name, stage in STAGES.items():
        command = cli.get_command(click.Context(cli), name)
        assert command is not None and command.help is not None
        assert command.help.split("\n\n")[0].replace("\n", " ") == stage.summary, name


@pytest.mark.parametrize(
    ("verbose", "shown"),
    [(False, {"sim.runs.run INFO", "alembic.runtime.plugins WARNING"}),
     (True, {"sim.runs.run INFO", "alembic.runtime.plugins WARNING", "alembic.runtime.plugins INFO"})],
)  # fmt: skip
def test_libraries_info_lines_only_with_verbose(verbose: bool, shown: set[str]) -> None:
    logs = """
import logging, sys
import click
from spinestudy.cli import STAGES, Stage, cli

@click.command("speak")
def speak() -> None:
    for name in ("sim.runs.run", "alembic.runtime.plugins"):
        for level in (logging.INFO, logging.WARNING):
            logging.getLogger(name).log(level, "%s %s", name, logging.getLevelName(level))

STAGES["speak"] = Stage("__main__:speak", "Log at every level.")
cli(sys.argv[1:], prog_name="spinestudy")
"""
    proc = subprocess.run(
        [sys.executable, "-c", logs, *(["--verbose"] if verbose else []), "speak"], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    lines = {line.split(": ", 1)[1] for line in proc.stderr.splitlines()}
    assert lines == shown | {"sim.runs.run WARNING"}


def test_docs_lists_and_prints_the_shipped_pages() -> None:
    listing = CliRunner().invoke(cli, ["docs"])
    assert listing.exit_code == 0 and "  deploy\n" in listing.output and "  survey\n" in listing.output
    page = CliRunner().invoke(cli, ["docs", "deploy"])
    docs = Path(__file__).resolve().parents[1] / "docs"
    assert page.exit_code == 0 and page.output == (docs / "deploy.md").read_text(encoding="utf-8")
    unknown = CliRunner().invoke(cli, ["docs", "nope"])
    assert unknown.exit_code == 1 and unknown.output.startswith("Error: no documentation page 'nope'; the pages are: ")
