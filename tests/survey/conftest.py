"""Fixtures for the survey: a small real manifest of VP9 clips, and a database per backend.

Every database fixture runs once on SQLite and once on PostgreSQL; each test
module gets a fresh PostgreSQL database, dropped afterwards.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import secrets
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import httpx
import numpy as np
import pytest
from sqlalchemy import Engine, create_engine, text
from sqlalchemy.engine import make_url
from sqlalchemy.exc import ProgrammingError
from werkzeug.serving import make_server

from survey_app.config import SurveyConfig
from survey_app.context import services
from survey_app.simulate import SOURCE, USER_AGENT
from survey_app.simulate import Participant as SurveyParticipant
from tests.shared import build_once

if TYPE_CHECKING:
    from flask import Flask

POSTGRES_ENV = "SPINESTUDY_TEST_POSTGRES_URL"
STRATEGIES = ("stiffness", "foot", "time-real")
BASELINE = "fixed"
VARIANTS = 2
CLIP_S = 2.0
FPS = 15
PANEL = (128, 96)  # width, height of one panel
COLOURS = {"fixed": (0, 0, 255), "stiffness": (0, 200, 0), "foot": (255, 0, 0), "time-real": (0, 200, 200)}
# a real triad clip made by `spinestudy stimuli`: if set, every clip is a copy of it, so that the
# browser test's screenshot (docs/survey-trial.png) shows the robot participants see
SCREENSHOT_CLIP_ENV = "SPINESTUDY_SCREENSHOT_CLIP"
REPO = Path(__file__).resolve().parents[2]

STUDY_TOML = """
[study]
name = "survey-test"
seed = 1
baseline = "fixed"
strategies = ["stiffness", "foot", "time-real"]
duration_s = 2.0
variants = 2

[gaits.walk]
vx = 0.3

[survey]
consent_text = "Test consent: you will watch short robot videos.\\n\\nSecond paragraph."
allow_anonymous = true
max_events_per_trial = 30
entry_limit_per_address = 0  # every visitor comes from 127.0.0.1; test_hardening checks the limit on its own
min_watch_fraction = 0.05  # simulated visitors wait only this long; test_watching checks the real rule

[survey.endings.completed]
code = "TEST-DONE-42"

[survey.endings.no_consent]
code = "TEST-OUT-7"

[survey.attention]
count = 0  # test_watching and the browser tests run studies with attention checks

[exclusion]
speeder_fraction = 0.0  # simulated visitors answer instantly; test_admin_export checks the rule on its own
"""


def clip_frames(panels: tuple[str, ...], panel: tuple[int, int] = PANEL, clip_s: float = CLIP_S) -> list[np.ndarray]:
    """A few coloured discs moving left to right, one per panel (BGR)."""
    import cv2  # the video libraries load when a session first writes its clips, not at collection

    width, height = panel[0] * len(panels), panel[1]
    frames = int(clip_s * FPS)
    images = []
    for i in range(frames):
        frame = np.full((height, width, 3), 30, np.uint8)
        for k, strategy in enumerate(panels):
            x = k * panel[0] + 16 + int((panel[0] - 32) * i / frames)
            cv2.circle(frame, (x, height // 2), 12, COLOURS[strategy], -1)
        images.append(frame)
    return images


def write_clip(path: Path, panels: tuple[str, ...], panel: tuple[int, int] = PANEL, clip_s: float = CLIP_S) -> None:
    """The clip as VP9 WebM (OpenCV) and H.264 MP4 (PyAV's libx264, yuv420p, faststart), as render writes both."""
    import av
    import cv2

    images = clip_frames(panels, panel, clip_s)
    height, width = images[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"VP90"), FPS, (width, height))
    for frame in images:
        writer.write(frame)
    writer.release()
    with av.open(str(path.with_suffix(".mp4")), "w", options={"movflags": "+faststart"}) as container:
        stream = container.add_stream("libx264", rate=FPS, options={"preset": "veryfast", "threads": "1"})
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        for frame in images:
            container.mux(stream.encode(av.VideoFrame.from_ndarray(frame, format="bgr24").reformat(format="yuv420p")))
        container.mux(stream.encode(None))


def clip_entry(
    root: Path,
    clip_id: str,
    triad: str,
    variant: int,
    panels: tuple[str, ...],
    panel: tuple[int, int] = PANEL,
    clip_s: float = CLIP_S,
) -> dict[str, object]:
    path = root / "clips" / f"{clip_id}.webm"
    duration, width, height = clip_s, panel[0] * 3, panel[1]
    formats = (("webm", "vp9"), ("mp4", "h264"))
    if os.environ.get(SCREENSHOT_CLIP_ENV):
        from tests.videos import probe

        real = Path(os.environ[SCREENSHOT_CLIP_ENV])
        formats = tuple(f for f in formats if real.with_suffix(f".{f[0]}").is_file())  # those the stage wrote
        for fmt, _ in formats:
            shutil.copy(real.with_suffix(f".{fmt}"), path.with_suffix(f".{fmt}"))
        info = probe(path.with_suffix(f".{formats[0][0]}"))
        duration, width, height = info.duration_s, info.width, info.height
    else:
        write_clip(path, panels, panel, clip_s)
    files = {fmt: {"file": f"clips/{clip_id}.{fmt}", "sha256": "0" * 64, "codec": codec} for fmt, codec in formats}
    return {
        "clip_id": clip_id,
        "gait": "walk" if triad != "practice" else "practice",
        "triad": triad,
        "variant": variant,
        "panels": list(panels),
        "file": f"clips/{clip_id}.{formats[0][0]}",
        "sha256": "0" * 64,
        "files": files,
        "duration_s": duration,
        "width": width,
        "height": height,
        "fps": FPS,
        "runs": [],
    }


def build_stimuli(root: Path, panel: tuple[int, int] = PANEL, clip_s: float = CLIP_S) -> Path:
    """The test study's stimuli; `panel` is one robot's size (the real study's: 256 x 480), `clip_s` each clip's
    length (a test that watches many clips in real time makes them shorter)."""
    (root / "clips").mkdir(parents=True)
    clips = []
    pairs = [(a, b) for i, a in enumerate(STRATEGIES) for b in STRATEGIES[i + 1 :]]
    for a, b in pairs:
        first, second = sorted((a, b))
        for variant in range(VARIANTS):
            panels = (first, BASELINE, second) if variant == 0 else (BASELINE, second, first)
            clips.append(
                clip_entry(
                    root, f"walk-{first}-{second}-v{variant}", f"walk:{first}+{second}", variant, panels, panel, clip_s
                )
            )
    manifest = {
        "schema": 2,
        "study": "survey-test",
        "formats": ["webm", "mp4"],
        "seed": 1,
        "baseline": BASELINE,
        "strategies": list(STRATEGIES),
        "variants": VARIANTS,
        "render": {},
        "practice": clip_entry(root, "practice", "practice", 0, ("foot", BASELINE, "stiffness"), panel, clip_s),
        "clips": clips,
    }
    (root / "manifest.json").write_text(json.dumps(manifest, indent=1))
    (root / "study.toml").write_text(STUDY_TOML)
    return root


def waiting_for_a_lock(engine: Engine) -> bool:
    """Whether a connection to the database is blocked on a lock: on PostgreSQL a backend of this database
    waiting for one, on SQLite a writer queued on the database's writers file (Linux lists it in /proc/locks)."""
    if engine.dialect.name == "postgresql":
        waiting = (
            "SELECT count(*) FROM pg_stat_activity WHERE datname = current_database() AND wait_event_type = 'Lock'"
        )
        with engine.connect() as conn:
            return bool(conn.execute(text(waiting)).scalar())
    inode = str(Path(f"{engine.url.database}.writers").stat().st_ino)
    waiters = (line.split() for line in Path("/proc/locks").read_text().splitlines() if " -> " in line)
    return any(fields[6].rsplit(":", 1)[-1] == inode for fields in waiters)


def until_a_lock_is_awaited(engine: Engine, timeout_s: float = 60.0) -> None:
    """Return once another thread's transaction queues behind this test's: the order is then certain."""
    deadline = time.monotonic() + timeout_s
    while not waiting_for_a_lock(engine):
        assert time.monotonic() < deadline, "no transaction queued behind the lock"
        time.sleep(0.005)


@pytest.fixture(scope="session")
def stimuli(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_once(tmp_path_factory, "survey-stimuli", build_stimuli)


def postgres_server_url() -> str:
    url = os.environ.get(POSTGRES_ENV)
    if not url:
        pytest.fail(
            f"{POSTGRES_ENV} is not set: run the suite with `make test`, "
            "or export the URL `bash scripts/postgres.sh` prints"
        )
    return url


@pytest.fixture(scope="module", params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def db_url(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path_factory.mktemp('db') / 'survey.db'}"
        return
    server = make_url(postgres_server_url())
    name = f"spinestudy_test_{secrets.token_hex(4)}"
    admin = create_engine(server, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    yield server.set(database=name).render_as_string(hide_password=False)
    drop_database(admin, name)
    admin.dispose()


def drop_database(admin: Engine, name: str, timeout_s: float = 60.0) -> None:
    """DROP DATABASE ... WITH (FORCE), tried again while it cannot end a backend of another role: FORCE ends
    the test's own connections, but not an autovacuum worker (a superuser's) busy on the database."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with admin.connect() as conn:
                conn.execute(text(f'DROP DATABASE "{name}" WITH (FORCE)'))
            return
        except ProgrammingError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)  # polling until the worker is done


@pytest.fixture(scope="module")
def survey_config(db_url: str, stimuli: Path) -> SurveyConfig:
    return SurveyConfig(database_url=db_url, stimuli_dir=stimuli, study_file=stimuli / "study.toml")


@pytest.fixture(scope="module")
def app(survey_config: SurveyConfig) -> Iterator[Flask]:
    from survey_app.app import create_app

    app = create_app(survey_config)
    yield app
    services(app).engine.dispose()


@contextmanager
def serving(app: Flask) -> Iterator[str]:
    """The app on a free loopback port in this process (werkzeug, threaded), for a browser; yields its URL."""
    server = make_server("127.0.0.1", 0, app, threaded=True)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_port}"
    finally:
        server.shutdown()
        server.server_close()


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


START_TIMEOUT_S = 90.0  # workers import pandas and check the schema; slow on a loaded 2-core machine


class Server:
    """The survey under gunicorn as a real subprocess on 127.0.0.1, restartable after a kill."""

    def __init__(
        self,
        config: SurveyConfig,
        workers: int = 2,
        threads: int = 1,
        access_log: Path | None = None,
        env: dict[str, str] | None = None,
    ) -> None:
        self.config = config
        self.env = env or {}  # more environment for the workers (docs/deploy.md's, SPINESTUDY_CLOCK_SKEW_S)
        self.workers = workers
        self.threads = threads
        self.access_log = access_log  # "<method> <path> <status> <seconds>" per request
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc: subprocess.Popen[bytes] | None = None
        self.log = Path(f"{config.stimuli_dir}.gunicorn-{self.port}.log")

    def start(self) -> None:
        env = {
            **os.environ,
            "DATABASE_URL": self.config.database_url,
            "SPINESTUDY_STIMULI": str(self.config.stimuli_dir),
            "SPINESTUDY_STUDY": str(self.config.study_file),
            "SPINESTUDY_PROXIES": str(self.config.proxies),
            **self.env,
        }
        command = [
            sys.executable,
            "-m",
            "gunicorn",
            "--workers",
            str(self.workers),
            "--threads",
            str(self.threads),
            "--bind",
            f"127.0.0.1:{self.port}",
            "--graceful-timeout",
            "1",
            "survey_app.app:create_app()",
        ]
        if self.access_log is not None:
            command[-1:-1] = ["--access-logfile", str(self.access_log), "--access-logformat", "%(m)s %(U)s %(s)s %(L)s"]
        with open(self.log, "ab") as log:
            self.proc = subprocess.Popen(command, env=env, cwd=REPO, stdout=log, stderr=log, start_new_session=True)
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"gunicorn exited: {self.log.read_text()[-2000:]}")
            try:
                # a generous timeout: after a kill the check queues behind every participant's retried request
                if httpx.get(f"{self.url}/admin/login", timeout=10).status_code in (200, 503):
                    return
            except httpx.TransportError:
                time.sleep(0.1)
        raise RuntimeError(f"gunicorn did not start in {START_TIMEOUT_S:.0f} s")

    def kill(self) -> None:
        """SIGKILL the whole process group: master and workers die without any cleanup. Returns once the port
        refuses connections, so the server is down for every client (no worker left half-alive)."""
        assert self.proc is not None
        os.killpg(self.proc.pid, 9)
        self.proc.wait()
        deadline = time.monotonic() + START_TIMEOUT_S
        while self.accepts_connections():
            assert time.monotonic() < deadline, "a killed worker still holds the port"
            time.sleep(0.01)

    def accepts_connections(self) -> bool:
        with socket.socket() as sock:
            return sock.connect_ex(("127.0.0.1", self.port)) == 0

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, 15)
            self.proc.wait(timeout=10)


def database_digest(app: Flask, skip: tuple[str, ...] = ()) -> dict[str, str]:
    """A hash of every table's rows, to show that a refused request changed nothing."""
    from survey_app.models import Base

    digest = {}
    with services(app).read_sessions() as session:
        for table in Base.metadata.sorted_tables:
            if table.name in skip:
                continue
            rows = session.execute(table.select().order_by(*table.primary_key.columns)).all()
            digest[table.name] = hashlib.sha256(repr(rows).encode()).hexdigest()
    return digest


def participant_page_data(html: str) -> dict[str, str]:
    return dict(re.findall(r'data-([a-z-]+)="([^"]*)"', html))


class Visitor(SurveyParticipant):
    """A browser without JavaScript on the in-process app: follows the pages, keeps the cookies.

    Where the server says to wait before it believes an `ended`, an in-process
    app's database clock is advanced (`app` given) instead of sleeping.
    """

    def __init__(self, http: httpx.Client, retry_for_s: float = 60.0, app: Flask | None = None) -> None:
        super().__init__(http, retry_for_s)
        self.wait = services(app).clock.advance if app is not None else time.sleep

    def enter(self, **params: str) -> httpx.Response:
        return self.request("GET", "/", params=params)

    def screen(self, width: int = 1280, height: int = 800, pointer: str = "fine") -> httpx.Response:
        """The screen check's post, as screen.js sends it (before consent)."""
        return self.post_form("/screen", {"width": str(width), "height": str(height), "pointer": pointer})

    def consent_and_check_screen(self, **params: str) -> httpx.Response:
        self.enter(**params)
        self.screen()
        return self.post_form("/consent", {"consent": "accept"})

    def watch(self, clip_id: str) -> None:
        """Download the current trial's clip as the player does, play it, and end it once the server agrees."""
        page = self.request("GET", "/trial").text
        assert participant_page_data(page)["clip-id"] == clip_id
        self.request("GET", SOURCE.search(page).group(1))  # type: ignore[union-attr]
        assert (
            self.post_json("/api/event", {"clip_id": clip_id, "kind": "play", "media_time_s": 0.0}).status_code == 200
        )
        ended = self.post_json("/api/event", {"clip_id": clip_id, "kind": "ended", "media_time_s": 2.0})
        while ended.status_code == 409 and ended.json().get("wait_s", 0) > 0:
            self.wait(ended.json()["wait_s"])
            ended = self.post_json("/api/event", {"clip_id": clip_id, "kind": "ended", "media_time_s": 2.0})
        assert ended.status_code == 200, ended.text

    def answer(self, most: str = "L", least: str = "R", interact: str = "L", **extra: object) -> httpx.Response:
        """Watch and answer the current trial."""
        page = participant_page_data(self.request("GET", "/trial").text)
        self.watch(page["clip-id"])
        body = {
            "clip_id": page["clip-id"],
            "idempotency_key": page["key"],
            "most_natural": most,
            "least_natural": least,
            "interact": interact,
            **extra,
        }
        return self.post_json("/api/answer", body)

    def start(self, pid: str) -> dict[str, str]:
        """Consent, pass the screen check, answer the practice; returns the first counted trial's page data."""
        self.consent_and_check_screen(PROLIFIC_PID=pid, STUDY_ID="S", SESSION_ID="X")
        self.request("GET", "/start-practice")
        assert self.answer().status_code == 200
        return participant_page_data(self.request("GET", "/trial").text)


ADMIN_PASSWORD = "correct horse battery"


def logged_in_admin(app: Flask, make: Callable[..., Visitor]) -> Visitor:
    """A visitor logged in to /admin, the password set first."""
    from survey_app import credentials

    with services(app).sessions() as session:
        credentials.set_admin_password(session, ADMIN_PASSWORD)
    admin = make()
    admin.request("GET", "/admin/login")
    admin.post_form("/admin/login", {"password": ADMIN_PASSWORD})
    return admin


@pytest.fixture
def visitor(app: Flask) -> Iterator[Callable[..., Visitor]]:
    clients: list[httpx.Client] = []

    def make(remote_addr: str = "127.0.0.1", user_agent: str = USER_AGENT) -> Visitor:
        http = httpx.Client(
            transport=httpx.WSGITransport(app=app, remote_addr=remote_addr),
            base_url="http://testserver",
            headers={"User-Agent": user_agent},
        )
        clients.append(http)
        return Visitor(http, retry_for_s=0, app=app)

    yield make
    for http in clients:
        http.close()
