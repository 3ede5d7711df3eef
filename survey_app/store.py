"""Reading and writing the survey's tables: the only place that builds queries.

Functions take an open Session and leave committing to the caller, except
`submit_answer`, whose commit *is* the acknowledgement.
"""

from __future__ import annotations

import math
import random
import secrets
from collections import Counter
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from sqlalchemy import Select, delete, func, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, joinedload

from contracts.questionnaire import ItemAnswer
from spinestudy.errors import SpineStudyError
from spinestudy.study import AttentionChecks
from survey_app import attention
from survey_app.byteranges import covered
from survey_app.inputs import Answer, Rejected
from survey_app.models import (
    Assignment,
    ConsentText,
    Event,
    MediaDelivery,
    Participant,
    QuestionnaireAnswer,
    QuestionnaireResponse,
    Setting,
    Stimulus,
    Study,
    TrialResponse,
    Withdrawal,
    utcnow,
)
from survey_app.stimulus_sync import INSTRUCTED

PRACTICE_INDEX = -1
SOLO_INDEX = 100_000  # the first single-robot clip's place: after every trial, rated in a questionnaire
PILOT = "pilot"  # the platform of the researcher's preview runs: left out of exports and analysis by default
CONSENT_NOT_ASKED = "not-asked"  # screened out before the consent page: only the screen check's result is kept
REFUSED_ENDED = "ended-refused"  # logged when the server does not believe an `ended`
REFUSED_PROBLEM = "problem-refused"  # logged when a technical problem is reported without a real attempt
RETRY = "retry"  # the participant starts the trial's watching again (a limit reached, a problem not earned)
ERRORS = ("error",)
STALLS = ("stalled", "waiting")
IN_FLIGHT = timedelta(seconds=5)  # a response opened this recently and still sending may yet complete the clip
IN_FLIGHT_WAIT_S = 1.0  # how long a page waits for such a response before asking again (a few asks at most)


def database_now(session: Session) -> datetime:
    """The database's clock: the one clock every app host shares (PostgreSQL's `clock_timestamp()`, SQLite's host).

    Everything that decides watching, answer latency or exclusion is stamped
    with it, so a host whose own clock is off neither shortens nor blocks a watch.
    """
    if session.get_bind().dialect.name == "postgresql":
        stamped: datetime = session.scalars(select(func.clock_timestamp())).one()
        return stamped.astimezone(UTC)
    text: str = session.scalars(select(func.strftime("%Y-%m-%d %H:%M:%f", "now"))).one()
    return datetime.fromisoformat(text).replace(tzinfo=UTC)


@dataclass(frozen=True)
class WatchRules:
    """What the server needs before it believes a clip was watched (study.toml [survey])."""

    max_events: int
    min_watch_fraction: float  # of the clip's duration, first play to `ended`, on the server's clock


@dataclass(frozen=True)
class ProblemRules:
    """When a reported playback problem earns the technical-problem code (study.toml [survey])."""

    max_failures: int  # player errors reported on this attempt
    max_stall_s: float  # from the first stall report of this attempt, on the database's clock


@dataclass(frozen=True)
class AnswerRules:
    most_least_policy: str
    attention_fail_limit: int  # failed checks that end the study
    questionnaires_after: bool = False  # the study ends with questionnaires, not with the last trial's answer


@dataclass(frozen=True)
class Identity:
    """Who arrives at the entry URL, before anything is stored about them."""

    platform: str
    key: str
    platform_study_id: str = ""
    platform_session_id: str = ""
    submit_to: str = ""  # MTurk's turkSubmitTo, already checked against the allowed hosts

    @property
    def is_pilot(self) -> bool:
        return self.platform == PILOT


@dataclass(frozen=True)
class Ack:
    clip_id: str
    trial_index: int
    replay: bool
    completed: bool
    ended: str | None = None  # the participant left the study with this answer (e.g. "failed-attention")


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


def record_consent_text(session: Session, study_id: int, version: int, text: str, sha256: str) -> None:
    """Keep the consent text shown under `version`; changing the text of a version someone was shown is refused."""
    row = session.scalar(select(ConsentText).where(ConsentText.study_id == study_id, ConsentText.version == version))
    if row is None:
        session.add(ConsentText(study_id=study_id, version=version, sha256=sha256, text=text))
        return
    if row.sha256 == sha256:
        return
    shown = session.scalar(
        select(func.count()).where(Participant.study_id == study_id, Participant.consent_version == version)
    )
    if shown:
        raise SpineStudyError(
            f"the consent text differs from version {version}, which {shown} participant(s) were shown: "
            f"to show the new text, set [survey] consent_version = {version + 1} in the study file "
            "(the old text stays recorded with its version)"
        )
    row.sha256, row.text = sha256, text


def consent_texts(session: Session, study_id: int) -> list[ConsentText]:
    return list(
        session.scalars(select(ConsentText).where(ConsentText.study_id == study_id).order_by(ConsentText.version))
    )


@dataclass(frozen=True)
class ConsentShown:
    """Which consent text a participant was shown: its version and the SHA-256 of its exact text."""

    version: int
    sha256: str


def add_participant(
    session: Session,
    study_id: int,
    identity: Identity,
    consent: str,
    at: datetime | None = None,
    shown: ConsentShown | None = None,
) -> Participant:
    """Record consent given or declined, and which text; a declined participant gets nothing else stored."""
    participant = Participant(
        created_at=at or utcnow(),
        study_id=study_id,
        participant_key=identity.key,
        platform=identity.platform,
        platform_study_id=identity.platform_study_id,
        platform_session_id=identity.platform_session_id,
        submit_to=identity.submit_to or None,
        is_pilot=identity.is_pilot,
        consent=consent,
        consent_version=None if shown is None else shown.version,
        consent_sha256=None if shown is None else shown.sha256,
    )
    session.add(participant)
    session.flush()
    return participant


@dataclass(frozen=True)
class Screen:
    """What the screen check found: the window, the browser and device class, the page's pointer."""

    width: int
    height: int
    browser: str
    device: str
    os: str | None = None
    pointer_coarse: bool | None = None


def record_screen(participant: Participant, screen: Screen) -> None:
    participant.screen_width = screen.width
    participant.screen_height = screen.height
    participant.browser = screen.browser
    participant.device_class = screen.device
    participant.os = screen.os
    participant.pointer_coarse = screen.pointer_coarse


def end(participant: Participant, reason: str, at: datetime | None = None) -> None:
    """The participant leaves the study early (screened out, technical problem, failed attention checks)."""
    if participant.completed_at is None and participant.ended_at is None:
        participant.ended_at = at or utcnow()
        participant.ended_reason = reason


def variant_use(session: Session, study_id: int, abandon_after: timedelta, now: datetime) -> Counter[int]:
    """Participants per variant who count for balancing: completed, or still active within `abandon_after`.

    Someone who left early (screened out, a technical problem) or went idle
    before finishing no longer holds their variant's place.
    """
    rows = session.execute(
        select(
            Participant.variant, Participant.assigned_at, Participant.completed_at, func.max(TrialResponse.answered_at)
        )
        .outerjoin(TrialResponse, TrialResponse.participant_id == Participant.id)
        .where(Participant.study_id == study_id, Participant.variant.is_not(None), Participant.ended_at.is_(None))
        .group_by(Participant.id)
    )
    return Counter(
        variant
        for variant, assigned, completed, last_answer in rows
        if variant is not None
        and assigned is not None  # always, by the query and assign(); said for the types
        and (completed is not None or max(assigned, last_answer or assigned) >= now - abandon_after)
    )


def assign(
    session: Session,
    participant: Participant,
    checks: AttentionChecks,
    abandon_after: timedelta,
    at: datetime | None = None,
    solo_gait: str | None = None,
) -> None:
    """Give the participant the least-used variant, a seeded random order of its clips and the attention checks;
    with `solo_gait`, after them each strategy's single-robot clip of that gait, in a seeded random order."""
    if participant.assigned_at is not None:
        return
    now = at or utcnow()
    study = session.get_one(Study, participant.study_id)
    used = variant_use(session, study.id, abandon_after, now)
    variant = min(range(study.variants), key=lambda v: (used[v], v))
    seed = secrets.randbits(31)
    rng = random.Random(seed)
    of_study = select(Stimulus).where(Stimulus.study_id == study.id)
    trials = list(
        session.scalars(
            of_study.where(
                Stimulus.variant == variant,
                Stimulus.is_practice.is_(False),
                Stimulus.is_attention.is_(False),
                Stimulus.is_solo.is_(False),
            ).order_by(Stimulus.clip_id)
        )
    )
    rng.shuffle(trials)
    order: list[tuple[Stimulus, str | None]] = [(stimulus, None) for stimulus in trials]
    items = list(session.scalars(of_study.where(Stimulus.is_attention.is_(True)).order_by(Stimulus.clip_id)))
    traps = [s for s in items if s.attention_panel is not None]
    kind = attention.resolve_kind(checks, len(traps))
    if kind is not None:
        chosen = (
            rng.sample(traps, checks.count)
            if kind == "trap"
            else [s for s in items if s.triad == INSTRUCTED][: checks.count]
        )
        for place, item in zip(attention.positions(len(trials), checks), chosen, strict=True):
            expected = item.attention_panel if kind == "trap" else "".join(rng.sample("LMR", 3))
            order.insert(place, (item, expected))
    practice = session.scalars(of_study.where(Stimulus.is_practice.is_(True))).one()
    placed = list(enumerate([(practice, None), *order], start=PRACTICE_INDEX))
    if solo_gait is not None:
        solo = list(
            session.scalars(
                of_study.where(Stimulus.is_solo.is_(True), Stimulus.gait == solo_gait).order_by(Stimulus.clip_id)
            )
        )
        rng.shuffle(solo)
        placed += [(SOLO_INDEX + k, (stimulus, None)) for k, stimulus in enumerate(solo)]
    for index, (stimulus, expected) in placed:
        session.add(
            Assignment(
                participant_id=participant.id,
                stimulus_id=stimulus.id,
                trial_index=index,
                expected_answer=expected,
                media_token=secrets.token_urlsafe(24),
            )
        )
    participant.variant = variant
    participant.order_seed = seed
    participant.assigned_at = now


def _unanswered(participant_id: int) -> Select[Assignment]:
    """The participant's assignments without an answer (a trial's, or a single-robot clip's questionnaire page)."""
    return (
        select(Assignment)
        .outerjoin(TrialResponse, TrialResponse.assignment_id == Assignment.id)
        .outerjoin(QuestionnaireResponse, QuestionnaireResponse.assignment_id == Assignment.id)
        .where(
            Assignment.participant_id == participant_id,
            TrialResponse.id.is_(None),
            QuestionnaireResponse.id.is_(None),
        )
        .order_by(Assignment.trial_index)
        .options(joinedload(Assignment.stimulus))
    )


def current_assignment(session: Session, participant_id: int) -> Assignment | None:
    """The first assignment in order (practice first, single-robot clips last) that has no answer yet."""
    return session.scalar(_unanswered(participant_id).limit(1))


def open_assignments(session: Session, participant_id: int) -> list[Assignment]:
    """The participant's unanswered assignments in order, the current one first."""
    return list(session.scalars(_unanswered(participant_id)))


def _has_later_trial(session: Session, participant_id: int, trial_index: int) -> bool:
    """Trials are answered in order, so any later assignment is still open."""
    later = select(Assignment.id).where(
        Assignment.participant_id == participant_id, Assignment.trial_index > trial_index
    )
    return session.scalar(later.limit(1)) is not None


def trial_count(session: Session, participant_id: int) -> int:
    """The videos of the trial sequence: trials and attention checks, not the practice or the single-robot clips."""
    return (
        session.scalar(
            select(func.count()).where(
                Assignment.participant_id == participant_id,
                Assignment.trial_index >= 0,
                Assignment.trial_index < SOLO_INDEX,
            )
        )
        or 0
    )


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
    known = session.scalar(
        select(Stimulus.id).where(Stimulus.study_id == participant.study_id, Stimulus.clip_id == clip_id)
    )
    if known is None:
        raise Rejected("unknown", f"there is no clip {clip_id!r} in this study")
    raise Rejected("forbidden", f"clip {clip_id!r} is not assigned to you")


def stamp_started(session: Session, assignment_id: int, at: datetime | None = None) -> None:
    """Stamp the first page load only (a reload keeps it); `at` lets offline simulation replay a clock."""
    session.execute(
        update(Assignment)
        .where(Assignment.id == assignment_id, Assignment.started_at.is_(None))
        .values(started_at=at or database_now(session))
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
    rules: WatchRules,
    at: datetime | None = None,
) -> None:
    """Log a playback event of the current, shown trial; at most `rules.max_events` per trial.

    The first `play` starts the server's watch clock. The first `ended` counts
    only if the whole clip was delivered to this participant and at least
    `min_watch_fraction` of its duration passed since that play: otherwise the
    refusal is logged (`ended-refused`, committed) and answered 409. At the
    limit the answer is 429 with the way on: `retry_trial`.
    """
    assignment = current_shown(session, participant, clip_id)
    counted = session.execute(
        update(Assignment)
        .where(Assignment.id == assignment.id, Assignment.events < rules.max_events)
        .values(events=Assignment.events + 1)
        .execution_options(synchronize_session=False)
    )
    if counted.rowcount != 1:  # type: ignore[attr-defined]
        raise Rejected(
            "too-many",
            f"This video has reached its limit of {rules.max_events} playback events. "
            "Please press Try again to watch it once more from the start.",
            retry=True,
        )
    now = at or database_now(session)
    if kind == "play":
        assignment.plays += 1
        if assignment.play_started_at is None:
            assignment.play_started_at = now
    if kind == "ended" and assignment.first_ended_at is None:
        problem = _not_watched(session, assignment, rules, now)
        if problem is not None:
            session.add(
                Event(assignment_id=assignment.id, kind=REFUSED_ENDED, media_time_s=media_time_s, server_at=now)
            )
            session.commit()
            raise Rejected(
                problem[0], problem[1], wait_s=problem[2], retry=problem[0] == "unwatched" and not problem[2]
            )
        assignment.first_ended_at = now
    session.add(Event(assignment_id=assignment.id, kind=kind, media_time_s=media_time_s, server_at=now))


def _not_watched(
    session: Session, assignment: Assignment, rules: WatchRules, now: datetime
) -> tuple[str, str, float] | None:
    """Why an `ended` is not believed: the refusal's kind, message and seconds of waiting that may help; or None.

    `loading`: a response is still sending the clip, ask again shortly;
    `unwatched` with a wait: the watch time is short; without: waiting will
    not help (the clip was not delivered, or not played).
    """
    delivery = delivered(session, assignment.id, now)
    if not delivery.whole:
        if delivery.in_flight:
            return "loading", "The video is still loading; please wait a moment.", IN_FLIGHT_WAIT_S
        return "unwatched", "The video did not load from the server; please press Try again to load it.", 0.0
    if assignment.play_started_at is None:
        return "unwatched", "Please press Play and watch the video.", 0.0
    needed_s = rules.min_watch_fraction * assignment.stimulus.duration_s
    watched_s = (now - assignment.play_started_at).total_seconds()
    if watched_s < needed_s:
        return (
            "unwatched",
            "The video ended sooner than it can at normal speed; please watch it again, at normal speed, to its end.",
            math.ceil(round((needed_s - watched_s) * 1000.0, 6)) / 1000.0,  # never 0 while refusing; no float noise
        )
    return None


@dataclass(frozen=True)
class Delivered:
    """What the server has sent of an assignment's clip, as the union of its deliveries' ranges."""

    bytes: int  # of the best-covered file
    size: int | None  # that file's size; None: nothing delivered
    in_flight: bool  # a response opened within IN_FLIGHT is still sending

    @property
    def whole(self) -> bool:
        return self.size is not None and self.bytes >= self.size


def delivered(session: Session, assignment_id: int, now: datetime) -> Delivered:
    """Per file, the union of the byte ranges delivered (never their sum); the best-covered file counts."""
    rows = session.execute(
        select(
            MediaDelivery.fmt,
            MediaDelivery.size,
            MediaDelivery.first_byte,
            MediaDelivery.end_byte,
            MediaDelivery.opened_at,
        ).where(MediaDelivery.assignment_id == assignment_id)
    ).all()
    ranges: dict[tuple[str, int], list[tuple[int, int]]] = {}
    in_flight = False
    for fmt, size, first, end, opened in rows:
        if end is None:
            in_flight = in_flight or opened >= now - IN_FLIGHT
            continue
        ranges.setdefault((fmt, size), []).append((first, end))
    best = max(((covered(spans), size) for (_, size), spans in ranges.items()), default=(0, None))
    return Delivered(best[0], best[1], in_flight)


def open_delivery(
    session: Session, assignment_id: int, fmt: str, size: int, first_byte: int, sender: str, at: datetime
) -> int:
    """Record a response about to send bytes [first_byte, ...) of a clip file; returns its id for `close_delivery`."""
    row = MediaDelivery(
        assignment_id=assignment_id, fmt=fmt, size=size, first_byte=first_byte, sender=sender, opened_at=at
    )
    session.add(row)
    session.flush()
    return row.id


def close_delivery(session: Session, delivery_id: int, sent: int, at: datetime) -> None:
    """The response ended having delivered `sent` bytes from its first byte (0: nothing, e.g. closed early)."""
    session.execute(
        update(MediaDelivery)
        .where(MediaDelivery.id == delivery_id, MediaDelivery.end_byte.is_(None))
        .values(end_byte=MediaDelivery.first_byte + sent, closed_at=at)
    )


def whole_file_delivered(session: Session, assignment_id: int, fmt: str, size: int) -> bool:
    """Whether this file is already wholly credited (then a request for it need not be recorded)."""
    spans = session.execute(
        select(MediaDelivery.first_byte, MediaDelivery.end_byte).where(
            MediaDelivery.assignment_id == assignment_id,
            MediaDelivery.fmt == fmt,
            MediaDelivery.size == size,
            MediaDelivery.end_byte.is_not(None),
        )
    ).all()
    return covered((first, end) for first, end in spans if end is not None) >= size


def media_assignment(session: Session, participant: Participant, token: str) -> Assignment:
    """The participant's own assignment behind a media URL; anyone else's token is unknown."""
    assignment = session.scalar(
        select(Assignment).where(Assignment.media_token == token).options(joinedload(Assignment.stimulus))
    )
    if assignment is None or assignment.participant_id != participant.id:
        raise Rejected("unknown", "there is no such video for you")
    return assignment


def report_problem(
    session: Session, participant: Participant, clip_id: str, rules: ProblemRules, at: datetime | None = None
) -> str:
    """The page gave up on a clip: the participant leaves with the technical-problem code, if the attempt was real.

    Real means the server delivered bytes of the clip to this participant and,
    since the trial's last retry, either `max_failures` player errors were
    reported or a stall was reported at least `max_stall_s` ago on the
    database's clock. Otherwise the refusal is logged (`problem-refused`,
    committed, for the admin) and answered 409 with the way on: retry, after
    `wait_s` when only the stall's time is missing. Returns the reason stored.
    """
    assignment = current_shown(session, participant, clip_id)
    now = at or database_now(session)
    since = select(func.coalesce(func.max(Event.id), 0)).where(
        Event.assignment_id == assignment.id, Event.kind == RETRY
    )
    attempt = select(Event.kind, Event.server_at).where(
        Event.assignment_id == assignment.id, Event.id > since.scalar_subquery()
    )
    events = session.execute(attempt).all()
    errors = sum(kind in ERRORS for kind, _ in events)
    stalls = [moment for kind, moment in events if kind in STALLS]
    stalled_s = (now - min(stalls)).total_seconds() if stalls else 0.0
    reason = None
    if errors >= rules.max_failures:
        reason = "error"
    elif stalls and stalled_s >= rules.max_stall_s:
        reason = "stalled"
    got_bytes = delivered(session, assignment.id, now).bytes > 0
    if reason is not None and got_bytes:
        session.add(Event(assignment_id=assignment.id, kind="technical-problem", media_time_s=None, server_at=now))
        end(participant, f"technical-problem:{reason}", now)
        return reason
    session.add(Event(assignment_id=assignment.id, kind=REFUSED_PROBLEM, media_time_s=None, server_at=now))
    session.commit()
    if not got_bytes:
        message = "The video did not reach your browser. Please check your connection and press Try again."
        raise Rejected("unearned", message, retry=True, wait_s=0.0)
    if stalls and errors < rules.max_failures:
        wait_s = math.ceil(round((rules.max_stall_s - stalled_s) * 1000.0, 6)) / 1000.0
        raise Rejected("unearned", "The video is still stuck; please wait a little longer.", retry=True, wait_s=wait_s)
    message = "The video has not failed often enough to end the study; please press Try again."
    raise Rejected("unearned", message, retry=True, wait_s=0.0)


def retry_trial(session: Session, participant: Participant, clip_id: str, at: datetime | None = None) -> None:
    """Watch the current trial again from the start: its event limit, failures and stalls are counted afresh.

    The bytes already delivered stay credited; the watch clock restarts with
    the next play, unless the clip's `ended` was already believed.
    """
    assignment = current_shown(session, participant, clip_id)
    assignment.events = 0
    if assignment.first_ended_at is None:
        assignment.play_started_at = None
    now = at or database_now(session)
    session.add(Event(assignment_id=assignment.id, kind=RETRY, media_time_s=None, server_at=now))


def submit_answer(
    session: Session, participant: Participant, answer: Answer, rules: AnswerRules, at: datetime | None = None
) -> Ack:
    """Validate and store one answer, committed before returning.

    A repeat of an idempotency key returns the first acknowledgement; a second
    answer to the same clip under another key is refused. The unique
    constraints decide races between workers.
    """
    replay = _replay(session, participant, answer.idempotency_key)
    if replay is not None:
        return replay
    try:
        assignment = _answerable(session, participant, answer.clip_id)
    except Rejected:
        # An earlier attempt of this very post may have been committed since the first look: a worker killed
        # after sending its COMMIT leaves the database to finish it. That is this post's acknowledgement.
        session.rollback()
        replay = _replay(session, participant, answer.idempotency_key)
        if replay is not None:
            return replay
        raise
    check = assignment.expected_answer is not None
    confirmed = False if check else check_most_least(answer, rules.most_least_policy)
    now = at or database_now(session)
    completed, ended = False, None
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
                watched_to_end=assignment.first_ended_at is not None and assignment.first_ended_at <= now,
                answered_at=now,
            )
        )
        session.flush()
        if check and failed_checks(session, participant.id) >= rules.attention_fail_limit:
            ended = "failed-attention"
            end(participant, ended, now)
        else:
            last = not _has_later_trial(session, participant.id, assignment.trial_index)
            completed = last and not rules.questionnaires_after
            if completed:
                participant.completed_at = now
        session.commit()
    except IntegrityError:
        session.rollback()
        replay = _replay(session, participant, answer.idempotency_key)
        if replay is not None:
            return replay
        raise already_answered(assignment) from None
    return Ack(answer.clip_id, assignment.trial_index, replay=False, completed=completed, ended=ended)


@dataclass(frozen=True)
class QuestionnairePage:
    """One questionnaire page of a participant's study: a block, when it is asked, the strategy it rates."""

    block: str
    occasion: str  # before, after
    strategy: str = ""
    assignment_id: int | None = None  # the single-robot clip a per-strategy page rated


def questionnaire_pages_done(session: Session, participant_id: int) -> set[QuestionnairePage]:
    rows = session.execute(
        select(QuestionnaireResponse.block, QuestionnaireResponse.occasion, QuestionnaireResponse.strategy).where(
            QuestionnaireResponse.participant_id == participant_id
        )
    )
    return {QuestionnairePage(block, occasion, strategy) for block, occasion, strategy in rows}


def current_solo(session: Session, participant_id: int) -> Assignment | None:
    """The single-robot clip the participant rates now: their current assignment, once the trials are done."""
    current = current_assignment(session, participant_id)
    return current if current is not None and current.trial_index >= SOLO_INDEX else None


def submit_questionnaire(
    session: Session,
    participant: Participant,
    page: QuestionnairePage,
    key: str,
    answers: list[ItemAnswer],
    finishes: bool,
    at: datetime | None = None,
) -> bool:
    """Store one page's answers in one transaction, committed before returning; `finishes`: the study ends here.

    Returns False when the page was stored already (a retried post, or another
    tab's answer, which is kept): the unique constraints decide races between workers.
    """
    stored = session.scalar(select(QuestionnaireResponse).where(QuestionnaireResponse.idempotency_key == key))
    if stored is not None:
        if stored.participant_id != participant.id:
            raise Rejected("forbidden", "this idempotency key belongs to another participant")
        return False
    now = at or database_now(session)
    try:
        response = QuestionnaireResponse(
            participant_id=participant.id,
            block=page.block,
            occasion=page.occasion,
            strategy=page.strategy,
            assignment_id=page.assignment_id,
            idempotency_key=key,
            answered_at=now,
        )
        session.add(response)
        session.flush()
        session.add_all(
            QuestionnaireAnswer(response_id=response.id, item=answer.item, value=answer.value, detail=answer.detail)
            for answer in answers
        )
        if finishes and participant.completed_at is None:
            participant.completed_at = now
        session.commit()
    except IntegrityError:
        session.rollback()
        return False
    return True


def questionnaire_records(
    session: Session, study_id: int, pilots: bool = False
) -> list[tuple[QuestionnaireResponse, QuestionnaireAnswer, Participant]]:
    """Every stored questionnaire answer of a study with its page and participant, in a stable order."""
    query = (
        select(QuestionnaireResponse, QuestionnaireAnswer, Participant)
        .join(QuestionnaireAnswer, QuestionnaireAnswer.response_id == QuestionnaireResponse.id)
        .join(Participant, QuestionnaireResponse.participant_id == Participant.id)
        .where(Participant.study_id == study_id)
        .order_by(Participant.id, QuestionnaireResponse.id, QuestionnaireAnswer.id)
    )
    if not pilots:
        query = query.where(Participant.is_pilot.is_(False))
    return [tuple(row) for row in session.execute(query)]  # type: ignore[misc]


def attention_results(session: Session, participant_id: int | None = None) -> dict[int, tuple[int, int]]:
    """(checks answered, checks failed) per participant id."""
    query = (
        select(
            Assignment.participant_id,
            Assignment.expected_answer,
            Stimulus.attention_panel,
            TrialResponse.most_natural,
            TrialResponse.least_natural,
            TrialResponse.interact,
        )
        .join(TrialResponse, TrialResponse.assignment_id == Assignment.id)
        .join(Stimulus, Assignment.stimulus_id == Stimulus.id)
        .where(Assignment.expected_answer.is_not(None))
    )
    if participant_id is not None:
        query = query.where(Assignment.participant_id == participant_id)
    results: dict[int, tuple[int, int]] = {}
    for pid, expected, trap_panel, most, least, interact in session.execute(query):
        assert expected is not None  # the query keeps attention checks only
        answered, failed = results.get(pid, (0, 0))
        results[pid] = (
            answered + 1,
            failed + (not attention.passed(expected, trap_panel is not None, most, least, interact)),
        )
    return results


def failed_checks(session: Session, participant_id: int) -> int:
    return attention_results(session, participant_id).get(participant_id, (0, 0))[1]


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


def _answerable(session: Session, participant: Participant, clip_id: str) -> Assignment:
    """The assignment an answer to `clip_id` may be stored for now; else refused with why."""
    assignment = current_shown(session, participant, clip_id)
    if assignment.trial_index >= SOLO_INDEX:
        raise Rejected("conflict", "this robot is rated on its questionnaire page, not as a trial", next="/trial")
    if assignment.first_ended_at is None:
        raise Rejected("conflict", "the clip must be watched to its end before answering")
    return assignment


def _replay(session: Session, participant: Participant, key: str) -> Ack | None:
    stored = session.scalar(select(TrialResponse).where(TrialResponse.idempotency_key == key))
    if stored is None:
        return None
    if stored.participant_id != participant.id:
        raise Rejected("forbidden", "this idempotency key belongs to another participant")
    assignment = stored.assignment
    person = session.get_one(Participant, participant.id)
    return Ack(
        assignment.stimulus.clip_id,
        assignment.trial_index,
        replay=True,
        completed=person.completed_at is not None,
        ended=person.ended_reason,
    )


def get_setting(session: Session, key: str) -> str | None:
    row = session.get(Setting, key)
    return None if row is None else row.value


def withdraw(session: Session, study_id: int, participant_key: str, via: str, at: datetime | None = None) -> int:
    """Delete a withdrawn participant: answers, reasons, events, deliveries, assignments; keep an audit line.

    The audit line says when, through what and how many answers went, nothing about who. Returns that count.
    """
    people = list(
        session.scalars(
            select(Participant).where(Participant.study_id == study_id, Participant.participant_key == participant_key)
        )
    )
    if not people:
        raise SpineStudyError(f"no participant {participant_key!r} in this study (nothing deleted)")
    ids = [person.id for person in people]
    assignments = select(Assignment.id).where(Assignment.participant_id.in_(ids))
    answers = session.scalar(select(func.count()).where(TrialResponse.participant_id.in_(ids))) or 0
    session.execute(delete(Event).where(Event.assignment_id.in_(assignments)))
    session.execute(delete(MediaDelivery).where(MediaDelivery.assignment_id.in_(assignments)))
    session.execute(delete(TrialResponse).where(TrialResponse.participant_id.in_(ids)))
    pages = select(QuestionnaireResponse.id).where(QuestionnaireResponse.participant_id.in_(ids))
    session.execute(delete(QuestionnaireAnswer).where(QuestionnaireAnswer.response_id.in_(pages)))
    session.execute(delete(QuestionnaireResponse).where(QuestionnaireResponse.participant_id.in_(ids)))
    session.execute(delete(Assignment).where(Assignment.participant_id.in_(ids)))
    session.execute(delete(Participant).where(Participant.id.in_(ids)))
    session.add(Withdrawal(study_id=study_id, via=via, answers_deleted=answers, withdrawn_at=at or utcnow()))
    return answers


def withdrawals(session: Session, study_id: int) -> int:
    return session.scalar(select(func.count()).where(Withdrawal.study_id == study_id)) or 0


def put_setting(session: Session, key: str, value: str) -> None:
    row = session.get(Setting, key)
    if row is None:
        session.add(Setting(key=key, value=value))
    else:
        row.value = value


def trial_records(
    session: Session, study_id: int | None, pilots: bool = False
) -> list[tuple[TrialResponse, Assignment, Stimulus, Participant]]:
    """Every counted answer of a study (None: of all studies) with what it answered, in a stable order;
    the researcher's pilot runs only with `pilots`."""
    query = (
        select(TrialResponse, Assignment, Stimulus, Participant)
        .join(Assignment, TrialResponse.assignment_id == Assignment.id)
        .join(Stimulus, TrialResponse.stimulus_id == Stimulus.id)
        .join(Participant, TrialResponse.participant_id == Participant.id)
        .where(Stimulus.is_practice.is_(False), Stimulus.is_attention.is_(False))
        .order_by(Participant.id, Assignment.trial_index)
    )
    if study_id is not None:
        query = query.where(Participant.study_id == study_id)
    if not pilots:
        query = query.where(Participant.is_pilot.is_(False))
    rows = session.execute(query)
    return [tuple(row) for row in rows]  # type: ignore[misc]


def participants(session: Session, pilots: bool = False) -> list[Participant]:
    """Participants of every study: a platform id seen in another study (a pilot) is a duplicate.
    The researcher's own preview runs only with `pilots`."""
    query = select(Participant).order_by(Participant.id)
    return list(session.scalars(query if pilots else query.where(Participant.is_pilot.is_(False))))


def pilot_runs(session: Session, study_id: int) -> int:
    return (
        session.scalar(select(func.count()).where(Participant.study_id == study_id, Participant.is_pilot.is_(True)))
        or 0
    )


def counted_trials(session: Session, with_checks: bool = False) -> dict[int, tuple[int, int]]:
    """(counted trials assigned, answered) per participant id: not the practice, not attention checks;
    `with_checks`: every video of the sequence, as the trial page's "Video N of M" counts them."""
    counted = select(Stimulus.id).where(
        Stimulus.is_practice.is_(False), Stimulus.is_attention.is_(False), Stimulus.is_solo.is_(False)
    )
    sequence = (Assignment.trial_index >= 0) & (Assignment.trial_index < SOLO_INDEX)
    rows = session.execute(
        select(Assignment.participant_id, func.count(Assignment.id), func.count(TrialResponse.id))
        .outerjoin(TrialResponse, TrialResponse.assignment_id == Assignment.id)
        .where(sequence if with_checks else Assignment.stimulus_id.in_(counted))
        .group_by(Assignment.participant_id)
    )
    return {pid: (assigned, answered) for pid, assigned, answered in rows}


def last_answers(session: Session) -> dict[int, datetime]:
    return dict(
        session.execute(
            select(TrialResponse.participant_id, func.max(TrialResponse.answered_at)).group_by(
                TrialResponse.participant_id
            )
        ).all()
    )


def event_rows(session: Session, study_id: int) -> list[tuple[str, str, int, str, float | None, datetime]]:
    """Every playback event of a study: participant key, clip id, trial index, kind, media time, server time."""
    rows = session.execute(
        select(
            Participant.participant_key,
            Stimulus.clip_id,
            Assignment.trial_index,
            Event.kind,
            Event.media_time_s,
            Event.server_at,
        )
        .join(Assignment, Event.assignment_id == Assignment.id)
        .join(Participant, Assignment.participant_id == Participant.id)
        .join(Stimulus, Assignment.stimulus_id == Stimulus.id)
        .where(Participant.study_id == study_id)
        .order_by(Event.id)
    )
    return [tuple(row) for row in rows]  # type: ignore[misc]


def event_count(session: Session, study_id: int, kind: str) -> int:
    """Playback events of one kind in a study, e.g. technical problems refused."""
    return (
        session.scalar(
            select(func.count(Event.id))
            .join(Assignment, Event.assignment_id == Assignment.id)
            .join(Participant, Assignment.participant_id == Participant.id)
            .where(Participant.study_id == study_id, Event.kind == kind)
        )
        or 0
    )


def responses_per_clip(session: Session, study_id: int) -> list[tuple[str, int]]:
    rows = session.execute(
        select(Stimulus.clip_id, func.count(TrialResponse.id))
        .outerjoin(TrialResponse, TrialResponse.stimulus_id == Stimulus.id)
        .where(
            Stimulus.study_id == study_id,
            Stimulus.is_practice.is_(False),
            Stimulus.is_attention.is_(False),
            Stimulus.is_solo.is_(False),
        )
        .group_by(Stimulus.clip_id)
        .order_by(Stimulus.clip_id)
    )
    return [(clip_id, n) for clip_id, n in rows]
