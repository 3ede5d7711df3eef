"""`spinestudy survey ...`: serve, init-db, export, set-password, unlock-admin, rotate-secret,
migrate-manifest, simulate."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import click

from spinestudy.errors import SpineStudyError
from spinestudy.options import database_from_env, db_option, stimuli_option, study_option
from spinestudy.study import Study, load_study
from survey_app.config import SurveyConfig

if TYPE_CHECKING:  # SQLAlchemy loads when a command runs, not for --help
    from sqlalchemy import Engine

    from contracts.manifest import Manifest

STIMULI_HELP = "The stimuli folder: manifest.json and the clips, as `spinestudy stimuli` wrote them."


@click.group()
def survey() -> None:
    """Run the web survey, export its responses, simulate participants."""


@survey.command()
@stimuli_option(STIMULI_HELP)
@db_option
@study_option
@click.option("--host", default="127.0.0.1", show_default=True)
@click.option("--port", default=5000, show_default=True, type=click.IntRange(1, 65535))
@click.option("--secure-cookies", is_flag=True, help="Mark cookies Secure (behind HTTPS).")
def serve(stimuli_dir: Path, database_url: str, study_file: Path, host: str, port: int, secure_cookies: bool) -> None:
    """Run the development server (production: gunicorn, see `spinestudy docs deploy`)."""
    from survey_app.app import create_app

    app = create_app(SurveyConfig(database_url, stimuli_dir, study_file, secure_cookies))
    click.echo(f"survey on http://{host}:{port}/  admin on http://{host}:{port}/admin", err=True)
    app.run(host=host, port=port, threaded=True, use_reloader=False)


@survey.command("init-db")
@db_option
def init_db(database_url: str) -> None:
    """Create or upgrade the survey's tables (the server also does this at start)."""
    from survey_app.db import make_engine, schema_lock, upgrade

    engine = make_engine(database_url)
    try:
        with schema_lock(engine):
            before, after = upgrade(engine)
        where = engine.url.render_as_string(hide_password=True)
    finally:
        engine.dispose()
    if before is None:
        click.echo(f"created the survey's tables in {where} (schema {after})")
    elif before != after:
        click.echo(f"upgraded the survey's tables in {where} from schema {before} to {after}")
    else:
        click.echo(f"the survey's tables in {where} are up to date (schema {after})")


@survey.command()
@db_option
@study_option
@click.option("--out", type=click.Path(path_type=Path), required=True, help="responses.csv or responses.parquet")
@click.option("--pilots", is_flag=True, help="Include the researcher's preview runs (platform pilot).")
@click.option(
    "--questionnaires",
    type=click.Path(path_type=Path),
    help="Also write the questionnaires' answers, one row per participant and item (.csv or .parquet).",
)
def export(database_url: str, study_file: Path, out: Path, pilots: bool, questionnaires: Path | None) -> None:
    """Write all responses, one row per trial, with exclusions (spinestudy docs responses)."""
    from survey_app.db import session_factory
    from survey_app.export import check_destination, questionnaire_frame, responses_frame, write_responses

    check_destination(out)
    if questionnaires is not None:
        check_destination(questionnaires)
    study = load_study(study_file)
    with _existing_engine(database_url) as engine, session_factory(engine)() as session:
        frame = responses_frame(session, study.name, study.exclusion, pilots)
        answers = None
        if questionnaires is not None:
            answers = questionnaire_frame(session, study.name, study.survey.questionnaires, pilots)
    write_responses(frame, out)
    if questionnaires is not None and answers is not None:
        write_responses(answers, questionnaires)
        click.echo(f"wrote {len(answers)} questionnaire answers to {questionnaires}")
    click.echo(
        f"wrote {len(frame)} responses of {frame['participant_id'].nunique()} participants to {out} "
        f"({frame.attrs['withdrawn']} withdrawn, not included)"
    )


@survey.command("set-password")
@db_option
@click.option(
    "--print-hash", is_flag=True, help="Only print the hash, for the environment variable instead of the database."
)
@click.password_option("--password", prompt="Admin password", help="Prompted for when not given.")
def set_password(database_url: str, print_hash: bool, password: str) -> None:
    """Set the /admin password (stored as a salted hash)."""
    from survey_app import credentials
    from survey_app.db import session_factory

    if print_hash:
        click.echo(credentials.hash_password(password))
        return
    with _existing_engine(database_url) as engine, session_factory(engine)() as session:
        credentials.set_admin_password(session, password)
    click.echo("admin password set")


@survey.command("unlock-admin")
@db_option
def unlock_admin(database_url: str) -> None:
    """Clear every admin-login lock (per address, per browser and global), e.g. after an attack."""
    from survey_app import throttle
    from survey_app.db import session_factory

    with _existing_engine(database_url) as engine, session_factory(engine)() as session:
        cleared = throttle.unlock_logins(session)
        session.commit()
    click.echo(f"admin logins unlocked ({cleared} counters cleared)")


@survey.command("rotate-secret")
@db_option
def rotate_secret(database_url: str) -> None:
    """Replace the stored session key and end every admin session; restart the server afterwards."""
    from survey_app import credentials
    from survey_app.db import session_factory

    with _existing_engine(database_url) as engine, session_factory(engine)() as session:
        credentials.rotate_secret_key(session)
    click.echo(
        "new session key stored; admin sessions ended. Restart the server: old participant cookies then stop "
        "working, and participants continue where they were through their platform link."
    )
    if os.environ.get(credentials.SECRET_KEY_ENV):
        click.echo(f"note: {credentials.SECRET_KEY_ENV} is set and overrides the stored key; change it too", err=True)


@survey.command()
@click.argument("participant_id")
@db_option
@study_option
def withdraw(participant_id: str, database_url: str, study_file: Path) -> None:
    """Delete a participant who withdrew (answers, reasons, events); an audit line without personal data stays."""
    from survey_app import store
    from survey_app.db import session_factory

    name = load_study(study_file).name
    with _existing_engine(database_url) as engine, session_factory(engine)() as session:
        try:
            study = store.study_by_name(session, name)
        except LookupError as err:
            raise SpineStudyError(str(err)) from None
        answers = store.withdraw(session, study.id, participant_id, "cli")
        session.commit()
        total = store.withdrawals(session, study.id)
    click.echo(f"withdrew {participant_id}: {answers} answer(s) and their events deleted ({total} withdrawn so far)")


@survey.command("migrate-manifest")
@db_option
@stimuli_option(STIMULI_HELP)
@study_option
def migrate_manifest(database_url: str, stimuli_dir: Path, study_file: Path) -> None:
    """Accept re-encoded or moved clip files for the same clips (never a change of what a clip shows)."""
    from contracts.manifest import load_manifest
    from survey_app import stimulus_sync
    from survey_app.db import session_factory

    manifest = load_manifest(stimuli_dir)
    instructed = instructed_items(load_study(study_file), manifest)
    with _existing_engine(database_url) as engine, session_factory(engine)() as session:
        changes = stimulus_sync.migrate_manifest(session, manifest, stimuli_dir.resolve(), instructed)
        session.commit()
    for change in changes:
        click.echo(f"  {change}")
    click.echo(f"{len(changes)} change(s) adopted from {stimuli_dir / 'manifest.json'}")


def instructed_items(study: Study, manifest: Manifest) -> int:
    """How many instructed-response attention items the study's database holds (as create_app makes them)."""
    from survey_app.attention import resolve_kind

    kind = resolve_kind(study.survey.attention, len(manifest.attention))
    return study.survey.attention.count if kind == "instructed" else 0


@contextmanager
def _existing_engine(database_url: str) -> Iterator[Engine]:
    """An engine on an up-to-date schema, so a fresh database URL works as well as an old one."""
    from survey_app.db import make_engine, schema_lock, upgrade

    engine = make_engine(database_url)
    try:
        with schema_lock(engine):
            upgrade(engine)
        yield engine
    finally:
        engine.dispose()


@survey.command()
@click.option("--n", "n", type=click.IntRange(1), required=True, help="Number of simulated participants.")
@click.option(
    "--preferences", type=click.Path(path_type=Path), required=True, help="Preferences TOML (spinestudy docs survey)."
)
@click.option("--url", default=None, help="A running survey to drive over HTTP, e.g. http://127.0.0.1:5000.")
@click.option(
    "--db",
    "database_url",
    default=None,
    help="Write straight into this database instead (large offline studies); without --url, env DATABASE_URL.",
)
@stimuli_option(STIMULI_HELP)
@click.option("--seed", default=0, show_default=True, help="Seeds choices and participant ids.")
@click.option(
    "--concurrency", default=8, show_default=True, type=click.IntRange(1, 500), help="Participants at once (HTTP)."
)
@click.option(
    "--realtime",
    is_flag=True,
    help="Watch every clip for its duration and take time to answer (HTTP); else only as long as the server requires.",
)
@study_option
def simulate(
    n: int,
    preferences: Path,
    url: str | None,
    database_url: str | None,
    stimuli_dir: Path,
    seed: int,
    concurrency: int,
    realtime: bool,
    study_file: Path,
) -> None:
    """Simulated participants with known preferences take the study."""
    from contracts.manifest import load_manifest
    from contracts.preferences import load_preferences
    from survey_app import simulate as sim
    from survey_app.db import session_factory

    if url is None:
        database_url = database_from_env(database_url)
    if (url is None) == (database_url is None):
        raise click.UsageError("give exactly one of --url (drive a running survey) or --db (write directly)")
    prefs = load_preferences(preferences)
    manifest = load_manifest(stimuli_dir)
    if url is not None:
        blocks = load_study(study_file).survey.questionnaires if study_file.is_file() else {}
        outcomes = sim.simulate_http(url, manifest, prefs, n, seed, concurrency, realtime, blocks)
        answers = sum(len(o.acknowledged) for o in outcomes)
        errors = sum(o.errors for o in outcomes)
        click.echo(
            f"{sum(o.completed for o in outcomes)}/{n} participants completed, "
            f"{answers} answers acknowledged, {errors} errors"
        )
        if errors:
            raise click.ClickException(f"{errors} answers were refused; see the server log")
        return
    from survey_app.stimulus_sync import sync_stimuli

    assert database_url is not None  # exactly one of --url and --db, checked above
    settings = load_study(study_file)
    if settings.name != manifest.study:
        raise click.ClickException(
            f"the stimuli are for study {manifest.study!r}, but {study_file} describes {settings.name!r}"
        )
    with _existing_engine(database_url) as engine, session_factory(engine)() as session:
        study = sync_stimuli(session, manifest, stimuli_dir.resolve(), instructed=instructed_items(settings, manifest))
        session.commit()
        stored = sim.simulate_db(session, study.id, manifest, prefs, n, seed, settings)
    click.echo(f"{n} participants written, {stored} answers")
