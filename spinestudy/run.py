"""`spinestudy run`: the whole study, as plain functions the command calls.

It builds the stimuli (reusing every cached run and clip), opens the survey
database, says what a researcher needs to recruit (the survey URL, the entry
links for Prolific and MTurk, the admin password step) and serves the survey
until Ctrl-C. The demo drives that same running server with simulated
participants and analyses their votes, so a newcomer sees the whole loop,
stimuli to report, before recruiting anyone.

Each stage is reused through its own library function (`render.stimuli.make_stimuli`,
`survey_app.simulate.simulate_http`, `analysis.stage.analyse_to_folder`), each
returning a typed result; this module only sequences them and owns the server's
lifetime. It sits on top of the stages: with spinestudy/commands.py, the only
modules that import both the survey and the analysis (docs/architecture.md).
"""

from __future__ import annotations

import math
import os
import signal
import socket
import threading
from collections.abc import Callable, Iterator
from contextlib import closing, contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

from spinestudy.constants import DEFAULT_DATABASE_URL
from spinestudy.errors import SpineStudyError
from spinestudy.study import Study, load_study

if TYPE_CHECKING:  # the stages load only when the run starts, so `spinestudy --help` stays fast
    from flask import Flask

    from analysis.stage import AnalysisRun
    from render.stimuli import StimuliResult

DEFAULT_DEMO_DIR = Path("data/demo")
# The demo's visitors come without a recruiting link, and all from 127.0.0.1: no link needed, no per-address limit.
DEMO_SURVEY: dict[str, object] = {"allow_anonymous": True, "entry_limit_per_address": 0}
DEMO_CONCURRENCY = 50  # simulated participants at once; the threaded server takes them all
PROLIFIC_QUERY = "PROLIFIC_PID={{%PROLIFIC_PID%}}&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}"
MTURK_QUERY = "workerId=WORKER_ID&assignmentId=ASSIGNMENT_ID&hitId=HIT_ID"
WILDCARDS = ("0.0.0.0", "::", "")

Say = Callable[[str], object]  # where the lines for the researcher go (the command passes click.echo)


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
        + (
            f" (participants are sent to {study.survey.endings.completed.url})"
            if study.survey.endings.completed.url
            else ""
        ),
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
    lines.append("production (gunicorn, PostgreSQL, TLS): spinestudy docs deploy")
    return lines


def demo_seconds(clip_seconds: list[float], n: int, replay_mean: float, latency_mean_s: float) -> float:
    """Rough wall time of simulated participants who watch every clip in real time."""
    from contracts.preferences import PAGE_LOAD_S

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


def refuse_used_database(app: Flask, database_url: str) -> None:
    """The demo's simulated participants must not mix with anyone's real or earlier data."""
    from survey_app import store
    from survey_app.context import services

    with services(app).sessions() as session:
        if store.participants(session):
            raise SpineStudyError(f"the demo needs an empty database, but {database_url} already has participants")


@dataclass(frozen=True)
class DemoSettings:
    """`--demo`: how many simulated participants, their preferences, where the demo keeps its files."""

    participants: int
    preferences: Path
    directory: Path = DEFAULT_DEMO_DIR


@dataclass(frozen=True)
class DemoResult:
    """What the demo's simulated participants did and what the analysis of their votes recovered."""

    completed: int
    answers: int
    errors: int
    analysis: AnalysisRun
    ranking: dict[str, tuple[str, list[str]]]  # gait -> (metric ranked by, strategies most to least natural)
    report: Path


@dataclass(frozen=True)
class RunResult:
    """What `run_study` did: the stimuli it built, where it served, and the demo when there was one."""

    stimuli: StimuliResult
    database_url: str
    base_url: str
    demo: DemoResult | None = None


def run_study(
    study_file: Path,
    stimuli_dir: Path,
    database_url: str | None,
    host: str,
    port: int,
    workers: int | None,
    demo: DemoSettings | None = None,
    say: Say = print,
) -> RunResult:
    """Build the stimuli and serve the survey until Ctrl-C or SIGTERM; with `demo`, simulate, analyse, report, stop.

    Every check that needs no work (the study, the preferences, the port, the
    demo's database) runs before the stimuli are built.
    """
    from contracts.preferences import load_preferences
    from render.stimuli import make_stimuli
    from survey_app import credentials
    from survey_app.app import create_app
    from survey_app.config import SurveyConfig
    from survey_app.context import services

    study = load_study(study_file)
    if demo:
        load_preferences(demo.preferences)  # a bad file fails now, not after the stimuli are built
        real_dog = study.study.real_dog
        if real_dog not in study.strategies:
            raise SpineStudyError(
                f"the demo's analysis tests H3 on {real_dog!r}; add it to study.strategies in {study_file}, "
                "or name another in [study] real_dog"
            )
        demo.directory.mkdir(parents=True, exist_ok=True)
        database_url = database_url or fresh_sqlite(demo.directory)
    database_url = database_url or os.environ.get("DATABASE_URL", DEFAULT_DATABASE_URL)

    with closing(listen(host, port)) as sock:
        stimuli = make_stimuli(study_file, stimuli_dir, workers=workers, say=say)
        for line in stimuli.lines():
            say(line)
        app = create_app(
            SurveyConfig(database_url, stimuli_dir, study_file, survey_overrides=DEMO_SURVEY if demo else {})
        )
        engine = services(app).engine
        try:
            if demo:
                refuse_used_database(app, database_url)
            with services(app).sessions() as session:
                password_set = credentials.admin_password_hash(session) is not None
            with serving(app, host, sock) as bound_port:
                base_url = public_base_url(host, bound_port)
                for line in announce(base_url, services(app).study, database_url, password_set):
                    say(line)
                if demo:
                    local_url = f"http://127.0.0.1:{bound_port}" if host in WILDCARDS else base_url
                    result = run_demo(study, stimuli_dir, database_url, local_url, demo, say)
                    return RunResult(stimuli, database_url, base_url, result)
                say("serving until Ctrl-C")
                wait_for_interrupt()
            say("survey stopped; every acknowledged answer is in the database")
            return RunResult(stimuli, database_url, base_url)
        finally:
            engine.dispose()


def run_demo(
    study: Study, stimuli_dir: Path, database_url: str, url: str, demo: DemoSettings, say: Say = print
) -> DemoResult:
    """Simulated participants take the running survey in real time; then the analysis of their votes."""
    import pandas as pd

    from analysis.report import ranking
    from analysis.stage import analyse_to_folder
    from contracts.manifest import load_manifest
    from contracts.preferences import load_preferences
    from survey_app.export import questionnaires_from_database, responses_from_database
    from survey_app.simulate import simulate_http

    prefs = load_preferences(demo.preferences)
    manifest = load_manifest(stimuli_dir)
    n = demo.participants
    seconds = [manifest.practice.duration_s, *(c.duration_s for c in manifest.clips_for_variant(0))]
    wall_s = demo_seconds(seconds, n, prefs.replay_mean, prefs.latency_mean_s)
    about = f"{wall_s:.0f} s" if wall_s < 120 else f"{wall_s / 60:.0f} min"
    say(f"demo: {n} simulated participants watch every clip in real time (about {about})")
    outcomes = simulate_http(
        url,
        manifest,
        prefs,
        n,
        seed=0,
        concurrency=min(n, DEMO_CONCURRENCY),
        realtime=True,
        questionnaires=study.survey.questionnaires,
    )
    completed = sum(o.completed for o in outcomes)
    answers = sum(len(o.acknowledged) for o in outcomes)
    errors = sum(o.errors for o in outcomes)
    say(f"{completed}/{n} participants completed, {answers} answers acknowledged, {errors} errors")
    if errors:
        raise SpineStudyError(f"{errors} answers were refused; see the server log")
    report_dir = demo.directory / "report"
    analysed = analyse_to_folder(
        responses_from_database(database_url, study.name, study.exclusion),
        stimuli_dir,
        study,
        report_dir,
        real_dog=study.study.real_dog,
        questionnaires=questionnaires_from_database(database_url, study.name, study.survey.questionnaires),
    )
    say(
        f"analysed {analysed.included} of {analysed.participants} participants ({analysed.excluded} excluded); "
        f"wrote {', '.join(analysed.files)} to {report_dir}"
    )
    ranked = ranking(pd.read_csv(report_dir / "scores.csv"))
    for gait, (metric, order) in ranked.items():
        say(f"recovered ranking, {gait}: {' > '.join(order)} (by {metric})")
    report = (report_dir / "report.html").resolve()
    say(f"report: {report}")
    say("to run the study for real: spinestudy run (make run)")
    return DemoResult(completed, answers, errors, analysed, ranked, report)
