"""The commands that compose stages: `spinestudy init`, `run` and `analyse`.

They sit on top of every stage (docs/architecture.md): `run` sequences all of
them, and `analyse --db` reads the survey's database through the survey's own
export before handing the responses to the analysis, so neither stage imports
the other. Each command parses options, calls plain functions and prints their
typed results; the work lives in spinestudy/run.py and the stages, imported
inside the commands so that `--help` answers without loading them.
"""

from __future__ import annotations

import logging
from pathlib import Path

import click

from analysis.defaults import DEFAULT_RESAMPLES, REAL_DOG
from spinestudy.constants import DEFAULT_DATABASE_URL, STUDY_ENV
from spinestudy.errors import SpineStudyError
from spinestudy.options import database_from_env, stimuli_option, study_option
from spinestudy.run import DEFAULT_DEMO_DIR, DemoSettings, run_study
from spinestudy.scaffold import (
    PREFERENCES_FILE,
    STUDY_DEFAULT_HELP,
    doc_text,
    find_study_file,
    init_study,
    shipped_docs,
)
from spinestudy.study import load_study


@click.command("init")
@click.argument("directory", type=click.Path(file_okay=False, path_type=Path))
@click.option(
    "--from-clips",
    is_flag=True,
    help="A study built from filmed clips (DIR/clips and its clips.csv) instead of simulated runs.",
)
def init(directory: Path, from_clips: bool) -> None:
    """Write a study folder (study.toml, preferences.toml) to run the study from, anywhere."""
    for path in init_study(directory, from_clips):
        click.echo(f"wrote {path}")
    if from_clips:
        click.echo(
            f"put one clip per condition and gait in {directory / 'clips'} with a clips.csv (spinestudy docs "
            f"study-config), or film this project's runs there: cd {directory} && spinestudy film-runs --out clips; "
            "then: spinestudy run --demo"
        )
        return
    click.echo(
        f"edit {directory / 'study.toml'} (spinestudy docs study-config), then: cd {directory} && spinestudy run --demo"
    )


@click.command("run")
@click.option(
    "--study",
    "study_file",
    default=None,
    type=click.Path(dir_okay=False, path_type=Path),
    envvar=STUDY_ENV,
    show_envvar=True,
    help=f"The study TOML (spinestudy docs study-config)  [default: {STUDY_DEFAULT_HELP}]",
)
@stimuli_option("Stimuli folder; cached runs and clips are reused.")
@click.option(
    "--db",
    "database_url",
    default=None,
    help=f"Survey database URL (default: env DATABASE_URL, else {DEFAULT_DATABASE_URL}; "
    f"with --demo a fresh {DEFAULT_DEMO_DIR}/survey.db).",
)
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to serve on (0.0.0.0: every interface).")
@click.option("--port", default=5000, show_default=True, type=click.IntRange(0, 65535), help="0 picks a free port.")
@click.option("--workers", type=click.IntRange(1, 64), help="Processes for building the stimuli (default: all cores).")
@click.option(
    "--demo", is_flag=True, help="Drive the survey with simulated participants, analyse, write the report, stop."
)
@click.option(
    "--participants",
    "n_participants",
    default=30,
    show_default=True,
    type=click.IntRange(1, 10_000),
    help="Simulated participants (--demo).",
)
@click.option(
    "--preferences",
    default=None,
    type=click.Path(dir_okay=False, path_type=Path),
    help=f"Their known preferences (--demo; spinestudy docs analysis)  [default: {PREFERENCES_FILE} beside the study]",
)
@click.option(
    "--demo-dir",
    default=DEFAULT_DEMO_DIR,
    show_default=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Where --demo keeps its database and writes report/.",
)
def run(
    study_file: Path | None,
    stimuli_dir: Path,
    database_url: str | None,
    host: str,
    port: int,
    workers: int | None,
    demo: bool,
    n_participants: int,
    preferences: Path | None,
    demo_dir: Path,
) -> None:
    """Build the stimuli, serve the survey until Ctrl-C; with --demo, also simulate, analyse and report."""
    if demo and logging.getLogger().getEffectiveLevel() > logging.DEBUG:
        # the demo's participants are simulated: their requests are no news unless --verbose (serving, the
        # request log shows real participants arrive; other libraries' INFO lines spinestudy.cli filters out)
        logging.getLogger("werkzeug").setLevel(logging.WARNING)
    study_file = study_file or find_study_file()
    settings = (
        DemoSettings(n_participants, preferences or study_file.parent / PREFERENCES_FILE, demo_dir) if demo else None
    )
    run_study(study_file, stimuli_dir, database_url, host, port, workers, settings, say=click.echo)


@click.command("docs")
@click.argument("name", required=False)
def docs(name: str | None) -> None:
    """Print one of the documentation pages shipped with the package (without NAME: list them)."""
    pages = shipped_docs()
    if name is None:
        click.echo("documentation pages (spinestudy docs NAME):")
        for page in pages:
            click.echo(f"  {page}")
        return
    if name.removesuffix(".md") not in pages:
        raise SpineStudyError(f"no documentation page {name!r}; the pages are: {', '.join(pages)}")
    click.echo(doc_text(name.removesuffix(".md")), nl=False)


@click.command("analyse")
@click.option(
    "--db",
    "database_url",
    help="Survey database URL (sqlite:///… or postgresql://…); without --responses, env DATABASE_URL.",
)
@click.option(
    "--responses",
    "responses_file",
    type=click.Path(path_type=Path),
    help="An export from `spinestudy survey export` (.csv or .parquet).",
)
@click.option(
    "--questionnaires",
    "questionnaires_file",
    type=click.Path(path_type=Path),
    help="With --responses: the questionnaires' export (`survey export --questionnaires`); --db reads them itself.",
)
@stimuli_option("The stimuli folder holding manifest.json.", required=True)
@click.option("--cot", "cot_file", type=click.Path(path_type=Path), help="A sweep's cot.csv, for H2 and the CoT plot.")
@study_option
@click.option("--out", type=click.Path(path_type=Path), required=True, help="Output folder.")
@click.option(
    "--resamples",
    type=click.IntRange(10),
    default=DEFAULT_RESAMPLES,
    show_default=True,
    help="Bootstrap resamples (participants).",
)
@click.option("--seed", type=int, default=None, help="Bootstrap seed; default: the study's seed.")
@click.option(
    "--real-dog",
    default=None,
    help=f"The strategy H3 calls real-dog  [default: [study] real_dog, {REAL_DOG} unless set]",
)
def analyse(
    database_url: str | None,
    responses_file: Path | None,
    questionnaires_file: Path | None,
    stimuli_dir: Path,
    cot_file: Path | None,
    study_file: Path,
    out: Path,
    resamples: int,
    seed: int | None,
    real_dog: str | None,
) -> None:
    """Score naturalness, test H1-H4 and write tables, plots and report.html (docs/analysis.md)."""
    from analysis.questionnaires import read_questionnaires
    from analysis.responses import read_responses
    from analysis.stage import analyse_to_folder
    from survey_app.export import questionnaires_from_database, responses_from_database

    if responses_file is None:
        database_url = database_from_env(database_url)
    if (database_url is None) == (responses_file is None):
        raise SpineStudyError("give exactly one of --db URL or --responses FILE")
    if questionnaires_file is not None and responses_file is None:
        raise SpineStudyError("--questionnaires goes with --responses; --db reads the questionnaires itself")
    study = load_study(study_file)
    if responses_file is not None:
        responses = read_responses(responses_file)
        answers = None if questionnaires_file is None else read_questionnaires(questionnaires_file)
    else:
        assert database_url is not None  # exactly one of the two, checked above
        responses = responses_from_database(database_url, study.name, study.exclusion)
        responses.attrs["source"] = f"the database's export of study {study.name}"  # what an error names
        answers = questionnaires_from_database(database_url, study.name, study.survey.questionnaires)
    done = analyse_to_folder(
        responses, stimuli_dir, study, out, cot_file, resamples, seed, real_dog or study.study.real_dog, answers
    )
    click.echo(
        f"analysed {done.included} of {done.participants} participants ({done.excluded} excluded); "
        f"wrote {', '.join(done.files)} to {out}"
    )
