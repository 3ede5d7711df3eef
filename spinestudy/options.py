"""Command-line options every stage's commands share, so `--study`, `--stimuli` and `--db` read and default alike
everywhere, and fall back to the environment the server reads (`SPINESTUDY_STUDY`, `SPINESTUDY_STIMULI`,
`DATABASE_URL`)."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import click

from spinestudy.constants import DATABASE_URL_ENV, DEFAULT_DATABASE_URL, DEFAULT_STIMULI_DIR, STIMULI_ENV, STUDY_ENV
from spinestudy.scaffold import STUDY_DEFAULT_HELP, default_study_file

F = TypeVar("F", bound=Callable[..., Any])

study_option = click.option(
    "--study",
    "study_file",
    type=click.Path(dir_okay=False, path_type=Path),
    envvar=STUDY_ENV,
    show_envvar=True,
    default=default_study_file,
    show_default=STUDY_DEFAULT_HELP,
    help="The study TOML (spinestudy docs study-config).",
)


def stimuli_option(meaning: str, required: bool = False) -> Callable[[F], F]:
    """--stimuli: the folder holding manifest.json and the clips (default data/stimuli unless required)."""
    return click.option(
        "--stimuli",
        "stimuli_dir",
        type=click.Path(file_okay=False, path_type=Path),
        envvar=STIMULI_ENV,
        show_envvar=True,
        required=required,
        default=None if required else Path(DEFAULT_STIMULI_DIR),
        show_default=not required,
        help=meaning,
    )


db_option = click.option(
    "--db",
    "database_url",
    envvar=DATABASE_URL_ENV,
    show_envvar=True,
    default=DEFAULT_DATABASE_URL,
    show_default=True,
    help="The survey database: sqlite:///file.db or postgresql://user:pass@host/db.",
)


def database_from_env(given: str | None) -> str | None:
    """--db where it is one of two sources (analyse --responses, simulate --url): DATABASE_URL only if set."""
    return given if given is not None else os.environ.get(DATABASE_URL_ENV) or None
