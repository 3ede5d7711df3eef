"""Reading and writing the survey's tables: the only place that builds queries.

Functions take an open Session and leave committing to the caller, except
`submit_answer`, whose commit *is* the acknowledgement.
"""

from __future__ import annotations

import random
import secrets
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path

from sqlalchemy import delete, func, select, update
from sqlalchemy.dialects.postgresql import insert as postgres_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, joinedload

from spinestudy.errors import SpineStudyError
from survey_app.inputs import Answer, Rejected
from survey_app.manifest import Clip, Manifest
from survey_app.models import (
    Assignment,
    Event,
    LoginAttempt,
    Participant,
    Setting,
    Stimulus,
    Study,
    Throttle,
    TrialResponse,
    utcnow,
)

PRACTICE_INDEX = -1
MEANING = ("gait", "triad", "variant", "panels", "is_practice")  # what an answer to a clip is about
MEDIA = ("file", "sha256", "duration_s")  # how it is shown; migrate-manifest may change these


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


class ManifestChanged(SpineStudyError):
    """The manifest shows something else under clip ids the database already has."""


def sync_stimuli(session: Session, manifest: Manifest, stimuli_dir: Path, database: str = "the database") -> Study:
    """Create the study and the stimulus rows the database lacks; refuse a manifest that changed existing clips.

    Stored answers name clips by id, so a clip whose panels, file or hash
    differ from what the database recorded would silently relabel them.
    """
    study = session.scalar(select(Study).where(Study.name == manifest.study))
    if study is None:
        study = Study(name=manifest.study, baseline=manifest.baseline, variants=manifest.variants)
        session.add(study)
        session.flush()
    changes = manifest_changes(session, study, manifest, stimuli_dir)
    if changes:
        shown = "; ".join(changes[:3]) + (f"; and {len(changes) - 3} more" if len(changes) > 3 else "")
        raise ManifestChanged(
            f"{stimuli_dir / 'manifest.json'} differs from the stimuli recorded in {database} ({shown}): "
            "use a new database for new stimuli, or, if only the video files were re-encoded or moved, "
            f"run `spinestudy survey migrate-manifest --db URL --stimuli {stimuli_dir}`"
        )
    known = set(session.scalars(select(Stimulus.clip_id).where(Stimulus.study_id == study.id)))
    for clip, practice in _clips(manifest):
        if clip.clip_id not in known:
            session.add(_stimulus(study, clip, practice, stimuli_dir))
    return study


def _clips(manifest: Manifest) -> list[tuple[Clip, bool]]:
    return [(manifest.practice, True), *((c, False) for c in manifest.clips)]


def manifest_changes(
    session: Session, study: Study, manifest: Manifest, stimuli_dir: Path, fields: Sequence[str] = (*MEANING, *MEDIA)
) -> list[str]:
    """What the manifest changes in `fields` of the stored stimuli (and the study), one phrase each."""
    changes = [
        f"study {name} {getattr(study, name)!r} -> {getattr(manifest, name)!r}"
        for name in ("baseline", "variants")
        if getattr(study, name) != getattr(manifest, name)
    ]
    stored = {row.clip_id: row for row in session.scalars(select(Stimulus).where(Stimulus.study_id == study.id))}
    listed = {clip.clip_id: (clip, practice) for clip, practice in _clips(manifest)}
    for clip_id, row in sorted(stored.items()):
        if clip_id not in listed:
            changes.append(f"clip {clip_id} is no longer listed")
            continue
        new = _stimulus(study, *listed[clip_id], stimuli_dir)
        for name in fields:
            old_value, new_value = getattr(row, name), getattr(new, name)
            if name == "sha256" and old_value is None:
                continue  # recorded before hashes were kept: adopted by migrate-manifest
            if old_value != new_value:
                changes.append(f"clip {clip_id} {name} {old_value!r} -> {new_value!r}")
    return changes


def migrate_manifest(session: Session, manifest: Manifest, stimuli_dir: Path) -> list[str]:
    """Adopt re-encoded or moved files for the same clips; refuse any change to what a clip shows.

    Returns the media changes made (the caller commits). New clips are added
    as `sync_stimuli` would add them.
    """
    study = study_by_name(session, manifest.study)
    meaning = manifest_changes(session, study, manifest, stimuli_dir, MEANING)
    if meaning:
        raise ManifestChanged(
            f"{stimuli_dir / 'manifest.json'} changes what stored clips show ({'; '.join(meaning[:3])}): "
            "answers already given would be mislabelled, so these stimuli need a new database"
        )
    changes = manifest_changes(session, study, manifest, stimuli_dir, MEDIA)
    listed = {clip.clip_id: (clip, practice) for clip, practice in _clips(manifest)}
    for row in session.scalars(select(Stimulus).where(Stimulus.study_id == study.id)):
        new = _stimulus(study, *listed[row.clip_id], stimuli_dir)
        for name in MEDIA:
            setattr(row, name, getattr(new, name))
    session.flush()
    sync_stimuli(session, manifest, stimuli_dir)
    return changes


def _stimulus(study: Study, clip: Clip, practice: bool, stimuli_dir: Path) -> Stimulus:
    return Stimulus(
        study_id=study.id,
        clip_id=clip.clip_id,
        gait=clip.gait,
        triad=clip.triad,
        variant=clip.variant,
        panels="|".join(clip.panels),
        file=str(clip.path.relative_to(stimuli_dir)),
        sha256=clip.sha256,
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


def current_shown(session: Session, participant: Participant, clip_id: str) -> Assignment:
    """The participant's current trial, if it is `clip_id` and its page was shown; else refused with why."""
    assignment = assignment_for_clip(session, participant, clip_id)
    if assignment.response is not None:
        raise already_answered(assignment)
    current = current_assignment(session, participant.id)
    if current is None or current.id != assignment.id:
        raise Rejected("conflict", "this is not your current trial; answer the trials in order")
    if assignment.started_at is None:
        raise Rejected("conflict", "this trial's page has not been shown yet")
    return assignment


def already_answered(assignment: Assignment) -> Rejected:
    return Rejected(
        "answered",
        "This video was already answered, perhaps in another tab or window; that first answer is kept.",
        next="/trial",
    )


def record_event(
    session: Session,
    participant: Participant,
    clip_id: str,
    kind: str,
    media_time_s: float | None,
    max_events: int,
    at: datetime | None = None,
) -> None:
    """Log a playback event of the current, shown trial; at most `max_events` per trial."""
    assignment = current_shown(session, participant, clip_id)
    counted = session.execute(
        update(Assignment)
        .where(Assignment.id == assignment.id, Assignment.events < max_events)
        .values(events=Assignment.events + 1)
        .execution_options(synchronize_session=False)
    )
    if counted.rowcount != 1:  # type: ignore[attr-defined]
        raise Rejected("too-many", f"this trial has reached its limit of {max_events} playback events")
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
    if assignment.response is not None:
        raise already_answered(assignment)
    current = current_assignment(session, participant.id)
    if current is None or current.id != assignment.id:
        raise Rejected("conflict", "this is not your current trial; answer the trials in order")
    if assignment.first_ended_at is None:
        raise Rejected("conflict", "the clip must be watched to its end before answering")
    confirmed = check_most_least(answer, policy)
    now = at or utcnow()
    completed = False
    try:  # a concurrent duplicate may fail at the flush (PostgreSQL) or at the commit (SQLite)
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
        session.commit()
    except IntegrityError:
        session.rollback()
        replay = _replay(session, participant, answer.idempotency_key)
        if replay is not None:
            return replay
        raise already_answered(assignment) from None
    return Ack(answer.clip_id, assignment.trial_index, replay=False, completed=completed)


def check_most_least(answer: Answer, policy: str) -> bool:
    """Apply the study's most == least policy; returns whether the participant confirmed it."""
    if answer.most_natural != answer.least_natural:
        return False
    if policy == "block":
        raise Rejected("invalid", "the most natural and the least natural robot must be different")
    if policy == "warn" and not answer.confirm_same:
        raise Rejected(
            "confirm",
            "You chose the same robot as most and least natural. Please check your answer, "
            "or confirm that you mean it.",
        )
    return policy == "warn"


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


def locked_throttles(session: Session, scopes: Sequence[str], now: datetime) -> dict[str, Throttle]:
    """The throttle rows of `scopes`, created if missing, locked for this transaction (in one order: no deadlock)."""
    ordered = sorted(set(scopes))
    insert = postgres_insert if session.get_bind().dialect.name == "postgresql" else sqlite_insert
    session.execute(
        insert(Throttle)
        .values([{"scope": scope, "count": 0, "window_start": now} for scope in ordered])
        .on_conflict_do_nothing(index_elements=["scope"])
    )
    rows = session.scalars(
        select(Throttle).where(Throttle.scope.in_(ordered)).order_by(Throttle.scope).with_for_update()
        .execution_options(populate_existing=True)
    )
    return {row.scope: row for row in rows}


@dataclass(frozen=True)
class Backoff:
    """`free` failures are allowed; every further one locks the scope for `base_s` doubling up to `cap_s`."""

    free: int
    base_s: float
    cap_s: float
    forget_after: timedelta  # a scope without failures for this long starts again from zero

    def lock_for(self, failures: int) -> timedelta:
        doublings = min(max(failures - self.free, 0), 30)
        return timedelta(seconds=min(self.base_s * 2**doublings, self.cap_s))


def reserve_login(
    session: Session, scopes: dict[str, Backoff], remote_addr: str, now: datetime | None = None
) -> tuple[datetime | None, int | None]:
    """Count one login attempt against every scope, unless one is locked; the caller commits.

    The attempt counts as a failure until `login_succeeded` says otherwise, so
    concurrent guesses are counted before any is checked. Returns (the time a
    locked scope opens again, None) when refused, else (None, the attempt's id).
    """
    now = now or utcnow()
    rows = locked_throttles(session, list(scopes), now)
    locked = [row.locked_until for row in rows.values() if row.locked_until is not None and row.locked_until > now]
    if locked:
        return max(locked), None
    for scope, policy in scopes.items():
        row = rows[scope]
        if now - row.window_start > policy.forget_after:
            row.count = 0
        row.count += 1
        row.window_start = now
        if row.count >= policy.free:
            row.locked_until = now + policy.lock_for(row.count)
    attempt = LoginAttempt(remote_addr=remote_addr, at=now, success=False)
    session.add(attempt)
    session.flush()
    return None, attempt.id


def login_succeeded(session: Session, scopes: Sequence[str], reset: Sequence[str], attempt_id: int) -> None:
    """Undo a checked attempt's count: `reset` scopes (the address, the browser) start again, others lose one."""
    rows = locked_throttles(session, scopes, utcnow())
    for scope, row in rows.items():
        if scope in reset:
            row.count, row.locked_until = 0, None
        else:
            row.count = max(row.count - 1, 0)
    session.execute(update(LoginAttempt).where(LoginAttempt.id == attempt_id).values(success=True))


def count_entry(session: Session, scope: str, limit: int, window: timedelta, now: datetime | None = None) -> None:
    """Count one new participant against `scope` (an address) in a fixed window; refused over `limit`."""
    now = now or utcnow()
    session.execute(delete(Throttle).where(Throttle.scope.startswith("entry:"), Throttle.window_start < now - window))
    row = locked_throttles(session, [scope], now)[scope]
    if now - row.window_start >= window:
        row.count, row.window_start = 0, now
    if row.count >= limit:
        minutes = max(1, round((row.window_start + window - now).total_seconds() / 60))
        raise Rejected("too-many", f"Too many people have started the study from your network; please try again in {minutes} min.")
    row.count += 1


def unlock_logins(session: Session) -> int:
    """Clear every admin-login lock and count (the `unlock-admin` command); returns the scopes cleared."""
    return session.execute(delete(Throttle).where(Throttle.scope.startswith("login"))).rowcount  # type: ignore[attr-defined]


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
