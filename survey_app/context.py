"""What `create_app` prepared (`AppServices`), and per-request access to it: the DB session, the study, the
participant."""

from __future__ import annotations

import hashlib
import hmac
from dataclasses import dataclass
from datetime import datetime, timedelta

from flask import Flask, current_app, g, request, session
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

from contracts.manifest import Manifest
from spinestudy.study import Study
from survey_app import db as database
from survey_app import store
from survey_app.config import SurveyConfig
from survey_app.models import Participant
from survey_app.store import ConsentShown
from survey_app.texts import DesignNumbers

FAST_ENDPOINTS = ("api.event",)  # playback events: many, small, re-sent by a retrying page


def db() -> Session:
    """This request's one session: reading for GET, so page loads and videos never wait for writers;
    durable for every POST but the playback events (survey_app.db explains the kinds)."""
    if "db" not in g:
        made = current_services()
        if request.method in ("GET", "HEAD"):
            g.db = made.read_sessions()
        else:
            g.db = (made.fast_sessions if request.endpoint in FAST_ENDPOINTS else made.sessions)()
    return g.db


def fast_sessions() -> sessionmaker[Session]:
    """Sessions for work after a request's own session closed (crediting a clip's bytes once they were sent)."""
    return current_services().fast_sessions


def begin_write() -> None:
    """Let a GET page stamp something: its session's next transaction writes (fast)."""
    database.begin_write(db(), "fast")


@dataclass
class DatabaseClock:
    """Reads the database's clock for the app. Tests move it (`advance`) or hold it (`stop`) instead of
    sleeping; in production it is never moved, and reads `store.database_now`."""

    offset: timedelta = timedelta(0)
    stopped_at: datetime | None = None

    def read(self, session: Session) -> datetime:
        return (self.stopped_at or store.database_now(session)) + self.offset

    def advance(self, seconds: float) -> None:
        self.offset += timedelta(seconds=seconds)

    def stop(self, session: Session) -> None:
        self.stopped_at = store.database_now(session)


@dataclass(frozen=True)
class AppServices:
    """Everything the app's views share, made once by `create_app` (app.extensions holds it)."""

    config: SurveyConfig
    study: Study
    manifest: Manifest
    study_id: int
    design: DesignNumbers  # the numbers the participant-facing texts say
    consent: tuple[str, ConsentShown]  # the exact consent text shown, its version and SHA-256
    engine: Engine
    sessions: sessionmaker[Session]  # durable writes (survey_app.db explains the kinds)
    fast_sessions: sessionmaker[Session]  # playback events and credits: many, small, re-sent
    read_sessions: sessionmaker[Session]  # page loads and clips, which never wait for writers
    clock: DatabaseClock


EXTENSION = "spinestudy"  # the key of app.extensions


def services(app: Flask) -> AppServices:
    """The app's services, for code that holds the app (the CLI, the demo, tests)."""
    found = app.extensions[EXTENSION]
    if not isinstance(found, AppServices):
        raise TypeError(f"app.extensions[{EXTENSION!r}] is not the survey's AppServices")
    return found


def current_services() -> AppServices:
    """The services of the app handling this request."""
    return services(current_app)


def clock() -> DatabaseClock:
    return current_services().clock


def now() -> datetime:
    """The database's clock (every app host reads the same one), for what decides watching, latency or exclusion."""
    return clock().read(db())


def study() -> Study:
    return current_services().study


def study_id() -> int:
    return current_services().study_id


def design() -> DesignNumbers:
    """The numbers the participant-facing texts say: videos, checks, minutes."""
    return current_services().design


def consent_text() -> tuple[str, ConsentShown]:
    """The exact consent text shown, and its version and SHA-256."""
    return current_services().consent


def manifest() -> Manifest:
    return current_services().manifest


def config() -> SurveyConfig:
    return current_services().config


def preview_token() -> str:
    """The researcher's preview link's secret: derived from the session key, so it changes when the key rotates."""
    key = current_app.config["SECRET_KEY"].encode()
    return hmac.new(key, b"spinestudy-preview", hashlib.sha256).hexdigest()[:32]


def current_participant() -> Participant | None:
    """The participant this browser session belongs to, if they have consented."""
    participant_id = session.get("participant")
    if participant_id is None:
        return None
    participant = db().get(Participant, participant_id)
    if participant is None or participant.study_id != study_id():
        session.pop("participant", None)
        return None
    return participant
