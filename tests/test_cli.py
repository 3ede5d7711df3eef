"""The CLI's contract with a user: help, version, and one-line errors."""

import subprocess
import sys
from pathlib import Path

from click.testing import CliRunner

from spinestudy import __version__
from spinestudy.cli import cli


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


def test_docs_lists_and_prints_the_shipped_pages() -> None:
    listing = CliRunner().invoke(cli, ["docs"])
    assert listing.exit_code == 0 and "  deploy\n" in listing.output and "  survey\n" in listing.output
    page = CliRunner().invoke(cli, ["docs", "deploy"])
    docs = Path(__file__).resolve().parents[1] / "docs"
    assert page.exit_code == 0 and page.output == (docs / "deploy.md").read_text(encoding="utf-8")
    unknown = CliRunner().invoke(cli, ["docs", "nope"])
    assert unknown.exit_code == 1 and unknown.output.startswith("Error: no documentation page 'nope'; the pages are: ")
