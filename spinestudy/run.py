"""`spinestudy run`: the whole study in one command.

It builds the stimuli (reusing every cached run and clip), opens the survey
database, prints what a researcher needs to recruit (the survey URL, the entry
links for Prolific and MTurk, the admin password step) and serves the survey
until Ctrl-C. `--demo` drives that same running server with simulated
participants and analyses their votes, so a newcomer sees the whole loop,
stimuli to report, before recruiting anyone.

The stages are reused through their own commands (`stimuli`, `survey simulate`,
`analyse`), so this module only sequences them and owns the server's lifetime.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import threading
from collections.abc import Iterator
from contextlib import closing, contextmanager
from pathlib import Path
from types import FrameType

import click
import pandas as pd

from spinestudy.errors import SpineStudyError
from spinestudy.study import DEFAULT_STUDY_FILE, Study, load_study
from survey_app.cli import quiet
from survey_app.config import DEFAULT_DATABASE_URL, DEFAULT_STIMULI_DIR

DEFAULT_DEMO_DIR = Path("data/demo")
DEFAULT_PREFERENCES = Path("data/preferences.toml")
DEMO_CONCURRENCY = 50  # simulated participants at once; the threaded server takes them all
PROLIFIC_QUERY = "PROLIFIC_PID={{%PROLIFIC_PID%}}&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}"
MTURK_QUERY = "workerId=WORKER_ID&assignmentId=ASSIGNMENT_ID&hitId=HIT_ID"
WILDCARDS = ("0.0.0.0", "::", "")


def entry_links(base_url: str) -> dict[str, str]:
    """The participant entry URLs, as templates the recruiting platforms fill in."""
    return {"Prolific": f"{base_url}/?{PROLIFIC_QUERY}", "MTurk": f"{base_url}/?{MTURK_QUERY}"}


def public_base_url(host: str, port: int) -> str:
    """The address to give out: a wildcard bind is reached through this machine's name."""
    shown = socket.getfqdn() if host in WILDCARDS else host
    return f"http://{shown}:{port}"


def announce(base_url: str, study: Study, database_url: str, password_set: bool) -> list[str]:
    """What the researcher needs to start recruiting, one line each."""
    links = entry_links(base_url)
    lines = [
        f"survey:    {base_url}/",
        f"admin:     {base_url}/admin",
        f"Prolific:  {links['Prolific']}",
        f"MTurk:     {links['MTurk']}",
        f"           (an ExternalQuestion at {base_url}/ gets these ids appended by MTurk)",
        f"completion code: {study.survey.endings.completed.code}"
        + (f" (participants are sent to {study.survey.endings.completed.url})" if study.survey.endings.completed.url else ""),
    ]
    if study.survey.allow_anonymous:
        lines.append(f"without platform ids, {base_url}/ gives each visitor a generated id")
    if password_set:
        lines.append("admin password: set (change it with `spinestudy survey set-password --db URL`)")
    else:
        lines += [
            f"admin password: not set yet; run `spinestudy survey set-password --db {database_url}`",
            "                or export SPINESTUDY_ADMIN_PASSWORD_HASH=$(spinestudy survey set-password --print-hash)",
        ]
    lines.append("production (gunicorn, PostgreSQL, TLS): docs/deploy.md")
    return lines


def demo_seconds(clip_seconds: list[float], n: int, replay_mean: float, latency_mean_s: float) -> float:
    """Rough wall time of simulated participants who watch every clip in real time."""
    from survey_app.simulate import PAGE_LOAD_S

    one = sum(PAGE_LOAD_S + d * (1 + replay_mean) + latency_mean_s for d in clip_seconds)
    return one * math.ceil(n / DEMO_CONCURRENCY)


def listen(host: str, port: int) -> socket.socket:
    """The server's socket, bound first so a taken port fails before minutes of building stimuli."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
        sock.listen(128)
    except OSError as err:
        sock.close()
        raise SpineStudyError(f"cannot serve on {host}:{port}: {err.strerror}") from None
    return sock


@contextmanager
def serving(app: object, host: str, sock: socket.socket) -> Iterator[int]:
    """Serve `app` on a threaded WSGI server from a background thread; yields the port.

    The main thread stays free to wait for Ctrl-C or to run the demo. Leaving
    the block stops the serving loop and closes the socket. Answers commit
    before their response is sent, so a request cut at exit is retried by the
    participant's page and stored once (its idempotency key).
    """
    from werkzeug.serving import make_server

    port = sock.getsockname()[1]
    server = make_server(host, port, app, threaded=True, fd=sock.fileno())  # type: ignore[arg-type]
    sock.close()  # the server holds its own duplicate of the descriptor
    thread = threading.Thread(target=server.serve_forever, name="survey-server")
    thread.start()
    try:
        yield port
    finally:
        server.shutdown()
        thread.join()
        server.server_close()


def wait_for_interrupt() -> None:
    """Block until Ctrl-C or SIGTERM (how systemd and `kill` stop a service)."""
    stop = threading.Event()

    def on_signal(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        while not stop.wait(0.5):
            pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def fresh_sqlite(directory: Path) -> str:
    """A new, empty demo database (the demo's own file; an earlier demo's votes are removed)."""
    for path in directory.glob("survey.db*"):
        path.unlink()
    return f"sqlite:///{directory / 'survey.db'}"


def refuse_used_database(app: object, database_url: str) -> None:
    """The demo's simulated participants must not mix with anyone's real or earlier data."""
    from survey_app import store

    with app.extensions["spinestudy"]["sessions"]() as session:  # type: ignore[attr-defined]
        if store.participants(session):
            raise SpineStudyError(f"the demo needs an empty database, but {database_url} already has participants")


@click.command("run")
@click.option("--study", "study_file", default=DEFAULT_STUDY_FILE, show_default=True,
              type=click.Path(dir_okay=False, path_type=Path), help="The study TOML (docs/study-config.md).")
@click.option("--stimuli", "stimuli_dir", default=DEFAULT_STIMULI_DIR, show_default=True,
              type=click.Path(file_okay=False, path_type=Path), help="Stimuli folder; cached runs and clips are reused.")
@click.option("--db", "database_url", default=None,
              help=f"Survey database URL (default: env DATABASE_URL, else {DEFAULT_DATABASE_URL}; "
                   f"with --demo a fresh {DEFAULT_DEMO_DIR}/survey.db).")
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to serve on (0.0.0.0: every interface).")
@click.option("--port", default=5000, show_default=True, type=click.IntRange(0, 65535), help="0 picks a free port.")
@click.option("--workers", type=click.IntRange(1, 64), help="Processes for building the stimuli (default: all cores).")
@click.option("--demo", is_flag=True, help="Drive the survey with simulated participants, analyse, write the report, stop.")
@click.option("--participants", "n_participants", default=30, show_default=True, type=click.IntRange(1, 10_000),
              help="Simulated participants (--demo).")
@click.option("--preferences", default=DEFAULT_PREFERENCES, show_default=True,
              type=click.Path(dir_okay=False, path_type=Path), help="Their known preferences (--demo; docs/analysis.md).")
@click.option("--demo-dir", default=DEFAULT_DEMO_DIR, show_default=True, type=click.Path(file_okay=False, path_type=Path),
              help="Where --demo keeps its database and writes report/.")
@click.pass_context
def run(
    ctx: click.Context, study_file: Path, stimuli_dir: Path, database_url: str | None, host: str, port: int,
    workers: int | None, demo: bool, n_participants: int, preferences: Path, demo_dir: Path,
) -> None:
    """Build the stimuli, serve the survey until Ctrl-C; with --demo, also simulate, analyse and report."""
    quiet("alembic", "httpx", *(["werkzeug"] if demo else []))  # serving: the request log shows participants arrive
    from analysis.analyse import REAL_DOG
    from analysis.participants import load_preferences
    from render.stimuli import stimuli
    from survey_app import credentials
    from survey_app.app import create_app
    from survey_app.config import SurveyConfig

    study = load_study(study_file)
    if demo:
        load_preferences(preferences)  # a bad file fails now, not after the stimuli are built
        if REAL_DOG not in study.strategies:
            raise SpineStudyError(f"the demo's analysis tests H3 on {REAL_DOG!r}; add it to study.strategies in {study_file}")
        demo_dir.mkdir(parents=True, exist_ok=True)
        database_url = database_url or fresh_sqlite(demo_dir)
    database_url = database_url or os.environ.get("DATABASE_URL", DEFAULT_DATABASE_URL)

    with closing(listen(host, port)) as sock:
        ctx.invoke(stimuli, study_file=study_file, out=stimuli_dir, workers=workers)
        app = create_app(SurveyConfig(database_url, stimuli_dir, study_file, demo=demo))
        engine = app.extensions["spinestudy"]["engine"]
        try:
            if demo:
                refuse_used_database(app, database_url)
            with app.extensions["spinestudy"]["sessions"]() as session:
                password_set = credentials.admin_password_hash(session) is not None
            with serving(app, host, sock) as bound_port:
                base_url = public_base_url(host, bound_port)
                for line in announce(base_url, app.extensions["spinestudy"]["study"], database_url, password_set):
                    click.echo(line)
                if demo:
                    local_url = f"http://127.0.0.1:{bound_port}" if host in WILDCARDS else base_url
                    run_demo(ctx, study_file, stimuli_dir, database_url, local_url, n_participants, preferences, demo_dir)
                    return
                click.echo("serving until Ctrl-C")
                wait_for_interrupt()
            click.echo("survey stopped; every acknowledged answer is in the database")
        finally:
            engine.dispose()


def run_demo(
    ctx: click.Context, study_file: Path, stimuli_dir: Path, database_url: str, url: str, n: int,
    preferences: Path, demo_dir: Path,
) -> None:
    """Simulated participants take the running survey in real time; then the analysis of their votes."""
    from analysis.cli import analyse
    from analysis.participants import load_preferences
    from analysis.report import ranking
    from survey_app.cli import simulate
    from survey_app.manifest import load_manifest

    prefs = load_preferences(preferences)
    manifest = load_manifest(stimuli_dir)
    seconds = [manifest.practice.duration_s, *(c.duration_s for c in manifest.clips_for_variant(0))]
    wall_s = demo_seconds(seconds, n, prefs.replay_mean, prefs.latency_mean_s)
    about = f"{wall_s:.0f} s" if wall_s < 120 else f"{wall_s / 60:.0f} min"
    click.echo(f"demo: {n} simulated participants watch every clip in real time (about {about})")
    ctx.invoke(simulate, n=n, preferences=preferences, url=url, stimuli_dir=stimuli_dir,
               concurrency=min(n, DEMO_CONCURRENCY), realtime=True)
    report_dir = demo_dir / "report"
    ctx.invoke(analyse, database_url=database_url, stimuli_dir=stimuli_dir, study_file=study_file, out=report_dir)
    for gait, (metric, order) in ranking(pd.read_csv(report_dir / "scores.csv")).items():
        click.echo(f"recovered ranking, {gait}: {' > '.join(order)} (by {metric})")
    click.echo(f"report: {(report_dir / 'report.html').resolve()}")
    click.echo("to run the study for real: spinestudy run (make run)")

