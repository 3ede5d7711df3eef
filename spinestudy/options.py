"""Command-line options every stage's commands share, so `--study` reads and defaults alike everywhere."""

from __future__ import annotations

from pathlib import Path

import click

from spinestudy.scaffold import STUDY_DEFAULT_HELP, default_study_file

study_option = click.option(
    "--study",
    "study_file",
    type=click.Path(dir_okay=False, path_type=Path),
    default=default_study_file,
    show_default=STUDY_DEFAULT_HELP,
    help="The study TOML (docs/study-config.md).",
)
