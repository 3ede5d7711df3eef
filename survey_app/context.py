"""Per-request access to what `create_app` prepared: the DB session, the study, the participant."""

from __future__ import annotations

import hashlib
import hmac
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from flask import current_app, g, request, session
from sqlalchemy.orm import Session, sessionmaker

from contracts.manifest import Manifest
from spinestudy.study import Study
from survey_app import db as database
from survey_app import store
from survey_app.config import SurveyConfig
from survey_app.models import Participant
from survey_app.store import ConsentShown
from survey_app.texts import DesignNumbers


def _ext() -> dict[str, Any]:
    return current_app.extensions["spinestudy"]


FAST_ENDPOINTS = ("api.event",)  # playback events: many, small, re-sent by a retrying page


def db() -> Session:
    """This request's one session: reading for GET, so page loads and videos never wait for writers;
    durable for every POST but the playback events (survey_app.db explains the kinds)."""
    if "db" not in g:
        if request.method in ("GET", "HEAD"):
            kind = "read_sessions"
        else:
            kind = "fast_sessions" if request.endpoint in FAST_ENDPOINTS else "sessions"
        g.db = _ext()[kind]()
    return g.db


def fast_sessions() -> sessionmaker[Session]:
    """Sessions for work after a request's own session closed (crediting a clip's bytes once they were sent)."""
    return _ext()["fast_sessions"]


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


def clock() -> DatabaseClock:
    return _ext()["clock"]


def now() -> datetime:
    """The database's clock (every app host reads the same one), for what decides watching, latency or exclusion."""
    return clock().read(db())


def study() -> Study:
    return _ext()["study"]


def study_id() -> int:
    return _ext()["study_id"]


def design() -> DesignNumbers:
    """The numbers the participant-facing texts say: videos, checks, minutes."""
    return _ext()["design"]


def consent_text() -> tuple[str, ConsentShown]:
    """The exact consent text shown, and its version and SHA-256."""
    return _ext()["consent"]


def manifest() -> Manifest:
    return _ext()["manifest"]


def config() -> SurveyConfig:
    return _ext()["config"]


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
