"""Reading and writing the survey's tables: the only place that builds queries.

Functions take an open Session and leave committing to the caller, except
`submit_answer`, whose commit *is* the acknowledgement.
"""

from __future__ import annotations

import random
import secrets
from collections import Counter
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path

from sqlalchemy import func, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, joinedload

from survey_app.answers import Answer, Rejected, check_most_least
from survey_app.manifest import Clip, Manifest
from survey_app.models import (
    Assignment,
    Event,
    LoginAttempt,
    Participant,
    Setting,
    Stimulus,
    Study,
    TrialResponse,
    utcnow,
)

EVENT_KINDS = ("play", "ended", "pause", "seek-blocked")
PRACTICE_INDEX = -1


@dataclass(frozen=True)
class Identity:
    """Who arrives at the entry URL, before anything is stored about them."""

    platform: str
    key: str
    platform_study_id: str = ""
    platform_session_id: str = ""


@dataclass(frozen=True)
class Ack:
    clip_id: str
    trial_index: int
    replay: bool
    completed: bool


def sync_stimuli(session: Session, manifest: Manifest, stimuli_dir: Path) -> Study:
    """Create the study and any stimulus rows the database lacks; existing rows are kept."""
    study = session.scalar(select(Study).where(Study.name == manifest.study))
    if study is None:
        study = Study(name=manifest.study, baseline=manifest.baseline, variants=manifest.variants)
        session.add(study)
        session.flush()
    known = set(session.scalars(select(Stimulus.clip_id).where(Stimulus.study_id == study.id)))
    for clip, practice in [(manifest.practice, True), *((c, False) for c in manifest.clips)]:
        if clip.clip_id not in known:
            session.add(_stimulus(study, clip, practice, stimuli_dir))
    return study


def _stimulus(study: Study, clip: Clip, practice: bool, stimuli_dir: Path) -> Stimulus:
    return Stimulus(
        study_id=study.id,
        clip_id=clip.clip_id,
        gait=clip.gait,
        triad=clip.triad,
        variant=clip.variant,
        panels="|".join(clip.panels),
        file=str(clip.path.relative_to(stimuli_dir)),
        duration_s=clip.duration_s,
        is_practice=practice,
    )


def study_by_name(session: Session, name: str) -> Study:
    study = session.scalar(select(Study).where(Study.name == name))
    if study is None:
        raise LookupError(f"study {name!r} is not in the database")
    return study


def find_participant(session: Session, study_id: int, identity: Identity) -> Participant | None:
    return session.scalar(
        select(Participant).where(
            Participant.study_id == study_id,
            Participant.platform == identity.platform,
            Participant.participant_key == identity.key,
        )
    )


def add_participant(
    session: Session, study_id: int, identity: Identity, consent: str, at: datetime | None = None
) -> Participant:
    """Record consent given or declined; a declined participant gets nothing else stored."""
    participant = Participant(
        created_at=at or utcnow(),
        study_id=study_id,
        participant_key=identity.key,
        platform=identity.platform,
        platform_study_id=identity.platform_study_id,
        platform_session_id=identity.platform_session_id,
        consent=consent,
    )
    session.add(participant)
    session.flush()
    return participant


def record_screen(
    session: Session, participant: Participant, width: int, height: int, browser: str, device: str
) -> None:
    participant.screen_width = width
    participant.screen_height = height
    participant.browser = browser
    participant.device_class = device


def assign(session: Session, participant: Participant, at: datetime | None = None) -> None:
    """Give the participant the least-used variant and a seeded random order of its clips."""
    if participant.assigned_at is not None:
        return
    study = session.get_one(Study, participant.study_id)
    used = Counter(
        session.scalars(
            select(Participant.variant).where(Participant.study_id == study.id, Participant.variant.is_not(None))
        )
    )
    variant = min(range(study.variants), key=lambda v: (used[v], v))
    seed = secrets.randbits(31)
    stimuli = list(
        session.scalars(
            select(Stimulus)
            .where(Stimulus.study_id == study.id, Stimulus.variant == variant, Stimulus.is_practice.is_(False))
            .order_by(Stimulus.clip_id)
        )
    )
    random.Random(seed).shuffle(stimuli)
    practice = session.scalars(
        select(Stimulus).where(Stimulus.study_id == study.id, Stimulus.is_practice.is_(True))
    ).one()
    session.add(Assignment(participant_id=participant.id, stimulus_id=practice.id, trial_index=PRACTICE_INDEX))
    for index, stimulus in enumerate(stimuli):
        session.add(Assignment(participant_id=participant.id, stimulus_id=stimulus.id, trial_index=index))
    participant.variant = variant
    participant.order_seed = seed
    participant.assigned_at = at or utcnow()


def current_assignment(session: Session, participant_id: int) -> Assignment | None:
    """The first assignment in order (practice first) that has no answer yet."""
    return session.scalar(
        select(Assignment)
        .outerjoin(TrialResponse, TrialResponse.assignment_id == Assignment.id)
        .where(Assignment.participant_id == participant_id, TrialResponse.id.is_(None))
        .order_by(Assignment.trial_index)
        .options(joinedload(Assignment.stimulus))
        .limit(1)
    )


def _has_later_trial(session: Session, participant_id: int, trial_index: int) -> bool:
    """Trials are answered in order, so any later assignment is still open."""
    later = select(Assignment.id).where(Assignment.participant_id == participant_id, Assignment.trial_index > trial_index)
    return session.scalar(later.limit(1)) is not None


def trial_count(session: Session, participant_id: int) -> int:
    return session.scalar(
        select(func.count()).where(Assignment.participant_id == participant_id, Assignment.trial_index >= 0)
    ) or 0


def assignment_for_clip(session: Session, participant: Participant, clip_id: str) -> Assignment:
    """The participant's own assignment of a clip (with its stimulus and answer); anything else is refused."""
    assignment = session.scalar(
        select(Assignment)
        .join(Stimulus, Assignment.stimulus_id == Stimulus.id)
        .where(Assignment.participant_id == participant.id, Stimulus.clip_id == clip_id)
        .options(joinedload(Assignment.stimulus), joinedload(Assignment.response))
    )
    if assignment is not None:
        return assignment
    known = session.scalar(select(Stimulus.id).where(Stimulus.study_id == participant.study_id, Stimulus.clip_id == clip_id))
    if known is None:
        raise Rejected("unknown", f"there is no clip {clip_id!r} in this study")
    raise Rejected("forbidden", f"clip {clip_id!r} is not assigned to you")


def stamp_started(session: Session, assignment_id: int, at: datetime | None = None) -> None:
    """Stamp the first page load only (a reload keeps it); `at` lets offline simulation replay a clock."""
    session.execute(
        update(Assignment)
        .where(Assignment.id == assignment_id, Assignment.started_at.is_(None))
        .values(started_at=at or utcnow())
    )


def record_event(
    session: Session,
    participant: Participant,
    clip_id: str,
    kind: str,
    media_time_s: float | None,
    at: datetime | None = None,
) -> None:
    if kind not in EVENT_KINDS:
        raise Rejected("invalid", f"unknown event {kind!r}; expected one of {', '.join(EVENT_KINDS)}")
    assignment = assignment_for_clip(session, participant, clip_id)
    if assignment.response is not None:
        raise Rejected("conflict", f"clip {clip_id!r} is already answered")
    now = at or utcnow()
    if kind == "play":
        assignment.plays += 1
    if kind == "ended" and assignment.first_ended_at is None:
        assignment.first_ended_at = now
    session.add(Event(assignment_id=assignment.id, kind=kind, media_time_s=media_time_s, server_at=now))


def submit_answer(
    session: Session, participant: Participant, answer: Answer, policy: str, at: datetime | None = None
) -> Ack:
    """Validate and store one answer, committed before returning.

    A repeat of an idempotency key returns the first acknowledgement; a second
    answer to the same clip under another key is refused. The unique
    constraints decide races between workers.
    """
    replay = _replay(session, participant, answer.idempotency_key)
    if replay is not None:
        return replay
    assignment = assignment_for_clip(session, participant, answer.clip_id)
    current = current_assignment(session, participant.id)
    if current is None or current.id != assignment.id:
        if assignment.response is not None:
            raise Rejected("conflict", f"clip {answer.clip_id!r} is already answered")
        raise Rejected("conflict", "this is not your current trial; answer the trials in order")
    if assignment.first_ended_at is None:
        raise Rejected("conflict", "the clip must be watched to its end before answering")
    confirmed = check_most_least(answer, policy)
    now = at or utcnow()
    session.add(
        TrialResponse(
            assignment_id=assignment.id,
            participant_id=participant.id,
            stimulus_id=assignment.stimulus_id,
            idempotency_key=answer.idempotency_key,
            most_natural=answer.most_natural,
            least_natural=answer.least_natural,
            interact=answer.interact,
            reason=answer.reason,
            same_confirmed=confirmed,
            watched_to_end=assignment.first_ended_at <= now,
            answered_at=now,
        )
    )
    session.flush()
    completed = not _has_later_trial(session, participant.id, assignment.trial_index)
    if completed:
        participant.completed_at = now
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        replay = _replay(session, participant, answer.idempotency_key)
        if replay is not None:
            return replay
        raise Rejected("conflict", f"clip {answer.clip_id!r} is already answered") from None
    return Ack(answer.clip_id, assignment.trial_index, replay=False, completed=completed)


def _replay(session: Session, participant: Participant, key: str) -> Ack | None:
    stored = session.scalar(select(TrialResponse).where(TrialResponse.idempotency_key == key))
    if stored is None:
        return None
    if stored.participant_id != participant.id:
        raise Rejected("forbidden", "this idempotency key belongs to another participant")
    assignment = stored.assignment
    return Ack(
        assignment.stimulus.clip_id,
        assignment.trial_index,
        replay=True,
        completed=session.get_one(Participant, participant.id).completed_at is not None,
    )


def get_setting(session: Session, key: str) -> str | None:
    row = session.get(Setting, key)
    return None if row is None else row.value


def put_setting(session: Session, key: str, value: str) -> None:
    row = session.get(Setting, key)
    if row is None:
        session.add(Setting(key=key, value=value))
    else:
        row.value = value


def recent_login_failures(session: Session, remote_addr: str, window: timedelta) -> int:
    since: datetime = utcnow() - window
    return session.scalar(
        select(func.count()).where(
            LoginAttempt.remote_addr == remote_addr, LoginAttempt.at >= since, LoginAttempt.success.is_(False)
        )
    ) or 0


def record_login(session: Session, remote_addr: str, success: bool) -> None:
    session.add(LoginAttempt(remote_addr=remote_addr, success=success))


def trial_records(
    session: Session, study_id: int | None
) -> list[tuple[TrialResponse, Assignment, Stimulus, Participant]]:
    """Every counted answer of a study (None: of all studies) with what it answered, in a stable order."""
    query = (
        select(TrialResponse, Assignment, Stimulus, Participant)
        .join(Assignment, TrialResponse.assignment_id == Assignment.id)
        .join(Stimulus, TrialResponse.stimulus_id == Stimulus.id)
        .join(Participant, TrialResponse.participant_id == Participant.id)
        .where(Stimulus.is_practice.is_(False))
        .order_by(Participant.id, Assignment.trial_index)
    )
    if study_id is not None:
        query = query.where(Participant.study_id == study_id)
    rows = session.execute(query)
    return [tuple(row) for row in rows]  # type: ignore[misc]


def participants(session: Session) -> list[Participant]:
    """Participants of every study: a platform id seen in another study (a pilot) is a duplicate."""
    return list(session.scalars(select(Participant).order_by(Participant.id)))


def trial_spans(session: Session) -> dict[int, tuple[datetime | None, datetime | None]]:
    """Per participant: the first counted trial page load and the last counted answer."""
    rows = session.execute(
        select(Assignment.participant_id, func.min(Assignment.started_at), func.max(TrialResponse.answered_at))
        .outerjoin(TrialResponse, TrialResponse.assignment_id == Assignment.id)
        .where(Assignment.trial_index >= 0)
        .group_by(Assignment.participant_id)
    )
    return {pid: (first, last) for pid, first, last in rows}


def responses_per_clip(session: Session, study_id: int) -> list[tuple[str, int]]:
    rows = session.execute(
        select(Stimulus.clip_id, func.count(TrialResponse.id))
        .outerjoin(TrialResponse, TrialResponse.stimulus_id == Stimulus.id)
        .where(Stimulus.study_id == study_id, Stimulus.is_practice.is_(False))
        .group_by(Stimulus.clip_id)
        .order_by(Stimulus.clip_id)
    )
    return [(clip_id, n) for clip_id, n in rows]
