"""The survey's tables: study, stimulus, participant, assignment, trial response, questionnaire answers, event.

The constraints carry the "never lost, never double-counted" promise: one
response per (participant, clip) and per idempotency key, enforced by the
database whichever process or worker writes.
"""

from __future__ import annotations

import json
from datetime import UTC, datetime, timedelta

from sqlalchemy import (
    BigInteger,
    Boolean,
    CheckConstraint,
    DateTime,
    Float,
    ForeignKey,
    Integer,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
    false,
)
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

PANEL_CHECK = "IN ('L', 'M', 'R')"


_app_clock_skew = timedelta(0)


def utcnow() -> datetime:
    """This host's clock. What decides watching, answer latency or exclusion reads the database's clock instead
    (`store.database_now`), so hosts whose clocks disagree agree on those."""
    return datetime.now(UTC) + _app_clock_skew


def skew_app_clock(seconds: float) -> None:
    """Run this process as a host whose clock is `seconds` off (SPINESTUDY_CLOCK_SKEW_S), to show what it changes."""
    global _app_clock_skew
    _app_clock_skew = timedelta(seconds=seconds)


class UTCDateTime(TypeDecorator[datetime]):
    """Stores naive UTC, returns aware UTC: SQLite keeps no zone, PostgreSQL would convert."""

    impl = DateTime
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime given; use survey_app.models.utcnow()")
        return value.astimezone(UTC).replace(tzinfo=None)

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        return None if value is None else value.replace(tzinfo=UTC)


class Base(DeclarativeBase):
    pass


class Study(Base):
    __tablename__ = "study"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    baseline: Mapped[str] = mapped_column(String(100))
    variants: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class Stimulus(Base):
    __tablename__ = "stimulus"
    __table_args__ = (UniqueConstraint("study_id", "clip_id"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("study.id"))
    clip_id: Mapped[str] = mapped_column(String(200))
    gait: Mapped[str] = mapped_column(String(100))
    triad: Mapped[str] = mapped_column(String(200))
    variant: Mapped[int] = mapped_column(Integer)
    panels: Mapped[str] = mapped_column(String(300))  # strategies left to right, "|"-joined
    file: Mapped[str] = mapped_column(String(500))  # relative to the stimuli folder
    sha256: Mapped[str | None] = mapped_column(String(64))  # of the file; None in databases from before 0002
    sources: Mapped[str | None] = mapped_column(Text)  # JSON {format: {"file", "sha256"}}, WebM first; None before 0003
    duration_s: Mapped[float] = mapped_column(Float)
    is_practice: Mapped[bool] = mapped_column(Boolean, default=False)
    is_attention: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())
    attention_panel: Mapped[str | None] = mapped_column(String(1))  # a trap clip's broken robot
    is_solo: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())  # one robot, rated alone

    def panel_strategy(self, panel: str) -> str:
        return self.panels.split("|")["LMR".index(panel)]

    def media(self) -> dict[str, dict[str, str]]:
        """The clip's files by format (webm, mp4), in the manifest's order."""
        if self.sources:
            sources: dict[str, dict[str, str]] = json.loads(self.sources)
            return sources
        return {"webm": {"file": self.file, "sha256": self.sha256 or ""}}


class Participant(Base):
    __tablename__ = "participant"
    __table_args__ = (UniqueConstraint("study_id", "platform", "participant_key"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("study.id"))
    participant_key: Mapped[str] = mapped_column(String(200))  # platform id, or generated
    platform: Mapped[str] = mapped_column(String(20))  # prolific, mturk, anonymous
    platform_study_id: Mapped[str] = mapped_column(String(200), default="")
    platform_session_id: Mapped[str] = mapped_column(String(200), default="")
    consent: Mapped[str] = mapped_column(String(10))  # given, declined
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    browser: Mapped[str | None] = mapped_column(String(50))
    device_class: Mapped[str | None] = mapped_column(String(20))
    screen_width: Mapped[int | None] = mapped_column(Integer)
    screen_height: Mapped[int | None] = mapped_column(Integer)
    pointer_coarse: Mapped[bool | None] = mapped_column(Boolean)  # the page's `(pointer: coarse)`: a touch screen
    os: Mapped[str | None] = mapped_column(String(50))
    variant: Mapped[int | None] = mapped_column(Integer)
    order_seed: Mapped[int | None] = mapped_column(Integer)
    assigned_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    completed_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    ended_at: Mapped[datetime | None] = mapped_column(UTCDateTime)  # left early: screened out, technical problem, ...
    ended_reason: Mapped[str | None] = mapped_column(
        String(100)
    )  # e.g. "screened-out:mobile", "technical-problem:error"
    submit_to: Mapped[str | None] = mapped_column(String(200))  # MTurk's turkSubmitTo: where the HIT is submitted
    consent_version: Mapped[int | None] = mapped_column(Integer)  # [survey] consent_version shown
    consent_sha256: Mapped[str | None] = mapped_column(String(64))  # of the exact consent text shown
    is_pilot: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())  # the researcher's preview

    assignments: Mapped[list[Assignment]] = relationship(
        back_populates="participant", order_by="Assignment.trial_index"
    )


class Assignment(Base):
    """One clip in one participant's order; trial_index -1 is the practice trial."""

    __tablename__ = "assignment"
    __table_args__ = (
        UniqueConstraint("participant_id", "stimulus_id"),
        UniqueConstraint("participant_id", "trial_index"),
    )
    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participant.id"))
    stimulus_id: Mapped[int] = mapped_column(ForeignKey("stimulus.id"))
    trial_index: Mapped[int] = mapped_column(Integer)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    first_ended_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    plays: Mapped[int] = mapped_column(Integer, default=0)
    events: Mapped[int] = mapped_column(Integer, default=0, server_default="0")  # capped per trial
    expected_answer: Mapped[str | None] = mapped_column(String(3))  # an attention check's (survey_app.attention)
    media_token: Mapped[str | None] = mapped_column(String(64), unique=True)  # names this assignment's media URLs
    play_started_at: Mapped[datetime | None] = mapped_column(UTCDateTime)  # first play of this attempt, DB clock

    participant: Mapped[Participant] = relationship(back_populates="assignments")
    stimulus: Mapped[Stimulus] = relationship()
    response: Mapped[TrialResponse | None] = relationship(back_populates="assignment")


class TrialResponse(Base):
    __tablename__ = "trial_response"
    __table_args__ = (
        UniqueConstraint("participant_id", "stimulus_id"),
        CheckConstraint(f"most_natural {PANEL_CHECK}", name="most_natural_panel"),
        CheckConstraint(f"least_natural {PANEL_CHECK}", name="least_natural_panel"),
        CheckConstraint(f"interact {PANEL_CHECK}", name="interact_panel"),
    )
    id: Mapped[int] = mapped_column(primary_key=True)
    assignment_id: Mapped[int] = mapped_column(ForeignKey("assignment.id"), unique=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participant.id"))
    stimulus_id: Mapped[int] = mapped_column(ForeignKey("stimulus.id"))
    idempotency_key: Mapped[str] = mapped_column(String(64), unique=True)
    most_natural: Mapped[str] = mapped_column(String(1))
    least_natural: Mapped[str] = mapped_column(String(1))
    interact: Mapped[str] = mapped_column(String(1))
    reason: Mapped[str] = mapped_column(Text, default="")
    same_confirmed: Mapped[bool] = mapped_column(Boolean, default=False)
    watched_to_end: Mapped[bool] = mapped_column(Boolean)
    answered_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)

    assignment: Mapped[Assignment] = relationship(back_populates="response")


class QuestionnaireResponse(Base):
    """One questionnaire page a participant submitted: a block, when it was asked and, per strategy, for which.

    The unique constraints make a page stored once, whatever retries or workers do.
    """

    __tablename__ = "questionnaire_response"
    __table_args__ = (UniqueConstraint("participant_id", "block", "occasion", "strategy"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participant.id"), index=True)
    block: Mapped[str] = mapped_column(String(40))
    occasion: Mapped[str] = mapped_column(String(10))  # before, after (the trials)
    strategy: Mapped[str] = mapped_column(String(100), default="")  # the strategy rated; "" for other blocks
    assignment_id: Mapped[int | None] = mapped_column(ForeignKey("assignment.id"))  # the clip it rated, if any
    idempotency_key: Mapped[str] = mapped_column(String(64), unique=True)
    answered_at: Mapped[datetime] = mapped_column(UTCDateTime)

    answers: Mapped[list[QuestionnaireAnswer]] = relationship(order_by="QuestionnaireAnswer.id")


class QuestionnaireAnswer(Base):
    """One item's answer on a submitted page (contracts.questionnaire: the stored values)."""

    __tablename__ = "questionnaire_answer"
    __table_args__ = (UniqueConstraint("response_id", "item"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    response_id: Mapped[int] = mapped_column(ForeignKey("questionnaire_response.id"))
    item: Mapped[str] = mapped_column(String(40))
    value: Mapped[str] = mapped_column(Text)
    detail: Mapped[str] = mapped_column(Text, default="")  # a self-description's words


class Event(Base):
    """A playback event as the browser reported it, stamped with the server clock."""

    __tablename__ = "event"
    id: Mapped[int] = mapped_column(primary_key=True)
    assignment_id: Mapped[int] = mapped_column(ForeignKey("assignment.id"), index=True)
    kind: Mapped[str] = mapped_column(String(20))
    media_time_s: Mapped[float | None] = mapped_column(Float)
    server_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class MediaDelivery(Base):
    """One response carrying bytes of an assignment's clip file: what was sent, on the database's clock.

    A row is opened (`end_byte` NULL) before the body is sent and closed with
    the end of what was written to the socket (the app sends) or of the range
    the proxy was told to send (X-Accel-Redirect, X-Sendfile). The union of the
    closed rows' ranges per file is what the participant received.
    """

    __tablename__ = "media_delivery"
    id: Mapped[int] = mapped_column(primary_key=True)
    assignment_id: Mapped[int] = mapped_column(ForeignKey("assignment.id"), index=True)
    fmt: Mapped[str] = mapped_column(String(10))  # webm, mp4
    size: Mapped[int] = mapped_column(BigInteger)  # of the whole file
    first_byte: Mapped[int] = mapped_column(BigInteger)
    end_byte: Mapped[int | None] = mapped_column(BigInteger)  # exclusive; NULL while the response is being sent
    sender: Mapped[str] = mapped_column(String(20))  # app, x-accel-redirect, x-sendfile
    opened_at: Mapped[datetime] = mapped_column(UTCDateTime)
    closed_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class ConsentText(Base):
    """Each consent text a study has shown, by version: a participant's hash names the text they agreed to."""

    __tablename__ = "consent_text"
    __table_args__ = (UniqueConstraint("study_id", "version"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("study.id"))
    version: Mapped[int] = mapped_column(Integer)
    sha256: Mapped[str] = mapped_column(String(64))
    text: Mapped[str] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class Withdrawal(Base):
    """The audit line of a participant's withdrawal: when and how, nothing about who."""

    __tablename__ = "withdrawal"
    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("study.id"))
    withdrawn_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    via: Mapped[str] = mapped_column(String(10))  # cli, admin
    answers_deleted: Mapped[int] = mapped_column(Integer)


class Setting(Base):
    """Server-wide secrets shared by all workers: the session key and the admin password hash."""

    __tablename__ = "setting"
    key: Mapped[str] = mapped_column(String(100), primary_key=True)
    value: Mapped[str] = mapped_column(Text)


class LoginAttempt(Base):
    """Every admin login attempt that was checked, for the record (the limits are in `throttle`)."""

    __tablename__ = "login_attempt"
    id: Mapped[int] = mapped_column(primary_key=True)
    remote_addr: Mapped[str] = mapped_column(String(100), index=True)
    at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    success: Mapped[bool] = mapped_column(Boolean)


class Throttle(Base):
    """A counter per scope (an address's admin logins, all logins, an address's entries), locked row by row.

    Every check-and-count happens in one transaction holding this row
    (SELECT ... FOR UPDATE on PostgreSQL, the write lock on SQLite), so
    concurrent requests from many workers are counted exactly.
    """

    __tablename__ = "throttle"
    scope: Mapped[str] = mapped_column(String(200), primary_key=True)
    count: Mapped[int] = mapped_column(Integer, default=0)
    window_start: Mapped[datetime] = mapped_column(UTCDateTime, index=True)
    locked_until: Mapped[datetime | None] = mapped_column(UTCDateTime)


class AdminSession(Base):
    """A logged-in admin, server-side: logout, a new password or a rotated key delete the row."""

    __tablename__ = "admin_session"
    token_hash: Mapped[str] = mapped_column(String(64), primary_key=True)  # SHA-256 of the cookie's token
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime)


class AdminDevice(Base):
    """A browser that logged in before: it has its own login budget, so others' failures cannot lock it out."""

    __tablename__ = "admin_device"
    token_hash: Mapped[str] = mapped_column(String(64), primary_key=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
