"""The participant's pages: entry, consent, screen check, instructions, trials, completion.

Every page first asks `next_step` where this participant should be, so a
reload, the back button or a browser restart always lands on the right page.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path
from typing import Any

from flask import Blueprint, current_app, g, jsonify, redirect, render_template, request, session, url_for
from flask_wtf.csrf import generate_csrf
from sqlalchemy.exc import IntegrityError
from werkzeug.wrappers import Response

from contracts.manifest import MIME_TYPES
from spinestudy.questionnaires import steps, strategy_blocks
from survey_app import attention, mturk, store, texts, throttle
from survey_app.context import (
    begin_write,
    config,
    consent_text,
    current_participant,
    db,
    design,
    manifest,
    now,
    preview_token,
    study,
    study_id,
)
from survey_app.device import device_class, parse_user_agent
from survey_app.inputs import (
    ConsentForm,
    EntryQuery,
    FormInput,
    MediaPath,
    Rejected,
    SamplePath,
    ScreenForm,
    accepts,
)
from survey_app.media import send_clip, send_uncounted
from survey_app.models import Assignment, Participant
from survey_app.store import PRACTICE_INDEX, Identity

bp = Blueprint("participant", __name__)

LINK_NEEDED = (
    "Please open the study from your recruiting platform's link; if you had started, you continue where you left off."
)


def identity_from_args(args: EntryQuery) -> Identity | None:
    """The recruiting platform's ids from the entry URL; None when there are none."""
    if args.PROLIFIC_PID is not None:
        if args.STUDY_ID is None:
            raise Rejected("invalid", "the link's STUDY_ID is missing; please use the link from the study page")
        return Identity("prolific", args.PROLIFIC_PID, args.STUDY_ID, args.SESSION_ID or "")
    if args.workerId is not None:
        given = args.turkSubmitTo
        submit_to = "" if given is None else mturk.submit_origin(given, config().mturk_submit_hosts)
        return Identity("mturk", args.workerId, args.hitId or "", args.assignmentId or "", submit_to)
    if args.STUDY_ID or args.SESSION_ID or args.hitId or args.assignmentId:
        raise Rejected(
            "invalid",
            "the link lacks the participant id (PROLIFIC_PID or workerId); please use the link from the study page",
        )
    return None


# How each way out of the study is shown: its [survey.endings] entry, page title and message.
ENDINGS = {
    "completed": ("Thank you!", "You have completed the study."),
    "no_consent": ("Thank you", "You chose not to take part. Nothing but your choice was recorded."),
    "screened_out": ("This study needs another device", ""),
    "technical_problem": (
        "A technical problem",
        "The videos could not be played on your device or connection. We are sorry; your time so far is recorded.",
    ),
    "failed_attention": ("The study has ended", "You did not pass the attention checks, so the study ends here."),
}
ENDING_PATHS = {
    "completed": "/complete",
    "no_consent": "/screenout",
    "screened_out": "/screened-out",
    "technical_problem": "/technical-problem",
    "failed_attention": "/failed-attention",
}
SCREENED_OUT = {
    "mobile": "This study needs a computer with a larger screen; it cannot be done on a phone.",
    "tablet": "This study needs a computer with a mouse or trackpad; it cannot be done on a tablet.",
    "small-screen": "Your screen or window is too small to show the three robots side by side at full size.",
}


def ending_of(participant: Participant) -> str | None:
    if participant.consent == "declined":
        return "no_consent"
    if participant.completed_at is not None:
        return "completed"
    if participant.ended_reason is not None:
        return participant.ended_reason.split(":")[0].replace("-", "_")
    return None


def next_step(participant: Participant | None) -> str:
    """The page this browser belongs on: entry, the screen check, consent, questionnaires asked before the trials,
    instructions, trials, questionnaires asked after them, an ending."""
    if participant is None:
        pending = session.get("pending")
        if pending is None:
            return url_for("participant.entry")
        return url_for("participant.consent") if "screen" in pending else url_for("participant.screen")
    ending = ending_of(participant)
    if ending is not None:
        return url_for(f"participant.ending_{ending}")
    if participant.assigned_at is None:
        return url_for("participant.screen")
    questionnaire = pending_questionnaire(participant, "before")
    current = store.current_assignment(db(), participant.id)
    if questionnaire is None and current is not None and current.trial_index >= store.SOLO_INDEX:
        questionnaire = store.QuestionnairePage(strategy_blocks(study().survey.questionnaires)[0], "after")
    if questionnaire is None and current is None:
        questionnaire = pending_questionnaire(participant, "after")
    if questionnaire is not None:
        return url_for("questionnaire.page", occasion=questionnaire.occasion, block=questionnaire.block)
    if current is not None and current.trial_index == PRACTICE_INDEX and current.started_at is None:
        return url_for("participant.instructions")
    return url_for("participant.trial")


def pending_questionnaire(participant: Participant, occasion: str, besides: str = "") -> store.QuestionnairePage | None:
    """The first questionnaire page of `occasion` (before or after the trials) this participant has not answered,
    other than block `besides`."""
    names = [name for name in steps(study().survey.questionnaires, occasion) if name != besides]
    if not names:
        return None
    done = store.questionnaire_pages_done(db(), participant.id)
    pages = (store.QuestionnairePage(name, occasion) for name in names)
    return next((page for page in pages if page not in done), None)


def _page(status: int, title: str, message: str, code: str = "") -> tuple[str, int]:
    return render_template("message.html", title=title, message=message, code=code), status


def _elsewhere(participant: Participant | None) -> Response | None:
    """A redirect when this page is not the participant's current step."""
    target = next_step(participant)
    return None if target == request.path else redirect(target)


@bp.get("/")
@accepts(query=EntryQuery)
def entry() -> Any:
    args: EntryQuery = g.inputs
    ignored = sorted(set(request.args) - set(EntryQuery.model_fields))
    if ignored:  # names only: a value may be anything
        current_app.logger.info("entry link parameters ignored: %s", ", ".join(name[:40] for name in ignored[:10]))
    if args.workerId is not None or args.assignmentId == mturk.PREVIEW_ASSIGNMENT:
        g.frame_ancestors = mturk.FRAME_ANCESTORS  # MTurk shows the HIT in an iframe on its worker site
    if args.assignmentId == mturk.PREVIEW_ASSIGNMENT:
        return preview()
    if args.preview is not None:
        return pilot_entry(args.preview)
    try:
        identity = identity_from_args(args)
    except Rejected as err:
        return _page(400, "Invalid study link", err.message)
    if identity is not None and identity.platform == "mturk" and request.headers.get("Sec-Fetch-Dest") == "iframe":
        # a cookie in MTurk's iframe is a third-party cookie, which browsers drop: the study runs in its own tab
        return render_template("mturk_frame.html", link=request.full_path, description=consent_text()[0])
    if identity is None:
        if current_participant() is not None or "pending" in session:
            return redirect(next_step(current_participant()))
        if not study().survey.allow_anonymous:
            return _page(403, "Study link needed", LINK_NEEDED)
        identity = Identity("anonymous", f"anon-{secrets.token_hex(8)}")
    existing = store.find_participant(db(), study_id(), identity)
    session.permanent = True
    session.pop("pending", None)
    if existing is None:
        session.pop("participant", None)
        session["pending"] = identity.__dict__
        return redirect(url_for(".screen"))
    if existing.platform_study_id != identity.platform_study_id:
        session.pop("participant", None)
        return _page(
            403, "Another study", "This id took part through another study link; please use the link you started with."
        )
    if existing.completed_at is not None:
        return _page(403, "Already completed", "You have already completed this study. Thank you for taking part!")
    if identity.submit_to and existing.submit_to != identity.submit_to:
        begin_write()
        existing.submit_to = identity.submit_to
        db().commit()
    session["participant"] = existing.id  # recovered by platform id + study id, whatever happened to the old cookie
    return redirect(next_step(existing))


def pilot_entry(token: str) -> Any:
    """The researcher's preview link: each use starts a fresh pilot run of the whole study."""
    if not hmac.compare_digest(token, preview_token()):
        return _page(
            403, "Preview link not valid", "This link is not valid; the admin dashboard shows the current one."
        )
    session.pop("participant", None)  # an admin login in this browser stays
    session.permanent = True
    session["pending"] = Identity(store.PILOT, f"pilot-{secrets.token_hex(8)}").__dict__
    return redirect(url_for(".screen"))


def preview() -> str:
    """MTurk's preview of the HIT before a worker accepts it: what the task is and a sample clip; nothing stored."""
    sample = manifest().practice
    formats = [source.format for source in sample.sources] or ["webm"]
    return render_template(
        "preview.html",
        description=consent_text()[0],
        sources=[(url_for(".sample", fmt=fmt), MIME_TYPES[fmt]) for fmt in formats],
        width=sample.width,
        height=sample.height,
    )


def address_scope() -> str:
    """The entry throttle's key for this client address: keyed-hashed, so no address is stored."""
    key = current_app.config["SECRET_KEY"].encode()
    digest = hmac.new(key, (request.remote_addr or "unknown").encode(), hashlib.sha256).hexdigest()
    return f"entry:{digest[:32]}"


def add_participant(identity: Identity, consent: str) -> Participant:
    """A new participant row, within the per-address entry limit; one made in another tab a moment ago is reused."""
    settings = study().survey
    try:
        if settings.entry_limit_per_address:
            window = timedelta(minutes=settings.entry_limit_window_min)
            throttle.count_entry(db(), address_scope(), settings.entry_limit_per_address, window)
        participant = store.add_participant(db(), study_id(), identity, consent, shown=consent_text()[1])
        db().flush()
    except IntegrityError:  # the same person went on in another tab a moment ago
        db().rollback()
        found = store.find_participant(db(), study_id(), identity)
        if found is None:
            raise
        participant = found
    return participant


@bp.route("/consent", methods=["GET", "POST"])
@accepts(form=ConsentForm)
def consent() -> Any:
    """After the screen check: nobody is asked to consent who would be screened out."""
    pending = session.get("pending")
    if pending is None or "screen" not in pending:
        return redirect(next_step(current_participant()))
    if request.method != "POST":
        return render_template("consent.html", consent_text=consent_text()[0])
    form: ConsentForm = g.form
    screened = store.Screen(**pending["screen"])
    identity = Identity(**{key: value for key, value in pending.items() if key != "screen"})
    given = form.consent == "accept"
    participant = add_participant(identity, "given" if given else "declined")
    if given and participant.assigned_at is None and participant.ended_at is None:
        store.record_screen(participant, screened)
        settings = study().survey
        store.assign(
            db(),
            participant,
            settings.attention,
            timedelta(minutes=settings.abandon_after_min),
            None,
            study().rated_gait(),
        )
    db().commit()
    session.pop("pending")
    session["participant"] = participant.id
    return redirect(next_step(participant))


@accepts()
def ending() -> Any:
    """Every way out of the study: its code, and a redirect to the recruiting platform when a URL is set."""
    participant = current_participant()
    if (elsewhere := _elsewhere(participant)) is not None:
        return elsewhere
    assert participant is not None
    name = ending_of(participant)
    assert name is not None
    title, message = ENDINGS[name]
    if name == "screened_out":
        message = SCREENED_OUT.get((participant.ended_reason or "").partition(":")[2], message)
    settings = getattr(study().survey.endings, name)
    submit = ""
    if participant.platform == "mturk" and participant.submit_to and participant.platform_session_id:
        submit = mturk.submit_url(participant.submit_to)
        g.form_action = participant.submit_to
    return render_template(
        "ending.html",
        title=title,
        message=message,
        code=settings.code,
        url="" if submit else settings.target(),
        ending=name,
        submit=submit,
        assignment_id=participant.platform_session_id,
    )


for _name, _path in ENDING_PATHS.items():
    bp.add_url_rule(_path, endpoint=f"ending_{_name}", view_func=ending, methods=["GET"])


def required_screen() -> tuple[int, int]:
    """The window needed to show the three panels at full width (and the config's floor)."""
    widest = max(clip.width for clip in (manifest().practice, *manifest().clips, *manifest().attention))
    tallest = max(clip.height for clip in (manifest().practice, *manifest().clips, *manifest().attention))
    settings = study().survey
    return max(settings.min_screen_width_px, widest), max(settings.min_screen_height_px, tallest)


@bp.route("/screen", methods=["GET", "POST"])
@accepts(form=ScreenForm)
def screen() -> Any:
    """Device, pointer and window size, before consent; a participant from before consent-last is checked here too."""
    participant = current_participant()
    pending = session.get("pending")
    if (elsewhere := _elsewhere(participant)) is not None:
        return elsewhere
    need_w, need_h = required_screen()
    if request.method != "POST":
        return render_template("screen.html", need_w=need_w, need_h=need_h)
    form: ScreenForm = g.form
    agent = request.headers.get("User-Agent", "")[:1000]
    coarse = form.pointer == "coarse"
    found = parse_user_agent(agent)
    kind = device_class(agent, coarse)
    screened = store.Screen(
        form.width, form.height, found.browser, kind, found.os, None if form.pointer is None else coarse
    )
    settings = study().survey
    if (kind == "mobile" and not settings.allow_mobile) or (kind == "tablet" and not settings.allow_tablet):
        return screened_out(participant, pending, screened, kind)
    if form.width < need_w or form.height < need_h:
        if pending is not None:
            session["pending"] = {**pending, "tried": screened.__dict__}  # kept for "Leave the study" only
        return render_template("too_small.html", width=form.width, height=form.height, need_w=need_w, need_h=need_h)
    if participant is None:
        assert pending is not None  # _elsewhere sends a browser without either to the entry
        session["pending"] = {key: value for key, value in pending.items() if key != "tried"} | {
            "screen": screened.__dict__
        }
        return redirect(next_step(None))
    store.record_screen(participant, screened)
    store.assign(
        db(), participant, settings.attention, timedelta(minutes=settings.abandon_after_min), None, study().rated_gait()
    )
    db().commit()
    return redirect(next_step(participant))


def screened_out(
    participant: Participant | None, pending: dict[str, Any] | None, screened: store.Screen, kind: str
) -> Response:
    """End with the screened-out code; someone screened out before consent is stored with consent not asked."""
    if participant is None:
        assert pending is not None
        identity = Identity(**{key: value for key, value in pending.items() if key not in ("screen", "tried")})
        participant = add_participant(identity, store.CONSENT_NOT_ASKED)
        session.pop("pending")
        session["participant"] = participant.id
    store.record_screen(participant, screened)
    store.end(participant, f"screened-out:{kind}")
    db().commit()
    return redirect(next_step(participant))


@bp.post("/screen/leave")
@accepts(form=FormInput)
def leave_small_screen() -> Any:
    """A participant who cannot make the window large enough leaves with the screened-out code."""
    participant = current_participant()
    pending = session.get("pending")
    if participant is None and pending is not None and "tried" in pending:
        return screened_out(None, pending, store.Screen(**pending["tried"]), "small-screen")
    if participant is not None and participant.assigned_at is None and participant.ended_at is None:
        store.end(participant, "screened-out:small-screen")
        db().commit()
    return redirect(next_step(participant))


@bp.get("/instructions")
@accepts()
def instructions() -> Any:
    participant = current_participant()
    if (elsewhere := _elsewhere(participant)) is not None:
        return elsewhere
    assert participant is not None
    upcoming = store.open_assignments(db(), participant.id)
    checks = sum(a.expected_answer is not None for a in upcoming)
    return render_template(
        "instructions.html",
        trials=store.trial_count(db(), participant.id),
        checks=checks,
        minutes=design().minutes,
        practice_sources=media_sources(upcoming[0]),  # fetched while the instructions are read
    )


@bp.get("/start-practice")
@accepts()
def start_practice() -> Any:
    """Leaving the instructions: the practice trial counts as started from here on."""
    participant = current_participant()
    if participant is None or next_step(participant) != url_for(".instructions"):
        return redirect(next_step(participant))
    practice = store.current_assignment(db(), participant.id)
    assert practice is not None
    if request.method == "GET":  # not HEAD: a link checker or prefetch must not start the practice
        begin_write()
        store.stamp_started(db(), practice.id, now())
        db().commit()
    return redirect(url_for(".trial"))


def media_sources(assignment: Assignment) -> list[tuple[str, str]]:
    """(URL, MIME type) of each file of the assignment's clip, WebM first: the `<source>` elements."""
    return [
        (url_for("participant.media", token=assignment.media_token, fmt=fmt), MIME_TYPES[fmt])
        for fmt in assignment.stimulus.media()
    ]


@bp.get("/trial")
@accepts()
def trial() -> Any:
    participant = current_participant()
    if (elsewhere := _elsewhere(participant)) is not None:
        return elsewhere
    assert participant is not None
    shown = _shown_trial(participant)
    assignment = shown.assignment
    settings = study().survey
    need_w, need_h = required_screen()
    width, height = clip_size(assignment.stimulus.clip_id)
    return render_template(
        "trial.html",
        assignment=assignment,
        clip=assignment.stimulus,
        sources=media_sources(assignment),
        next_sources=media_sources(shown.upcoming[1]) if len(shown.upcoming) > 1 else [],
        total=shown.total,
        done=max(assignment.trial_index, 0),
        minutes_left=shown.minutes_left,
        key=shown.key,
        policy=shown.policy,
        instruction=shown.instruction,
        reason_max=settings.reason_max_chars,
        max_failures=settings.max_playback_failures,
        max_stall_s=settings.max_stall_s,
        need_w=need_w,
        need_h=need_h,
        width=width,
        height=height,
    )


@bp.get("/trial.json")
@accepts()
def trial_json() -> Any:
    """The current trial as data, for a client without a browser (survey_app.simulate): the clip, its position
    labels, its files and the answer form's fields and tokens. Anywhere else than a trial, the redirect the
    trial page gives."""
    participant = current_participant()
    target = next_step(participant)
    if target != url_for(".trial"):
        return redirect(target)
    assert participant is not None
    shown = _shown_trial(participant)
    assignment = shown.assignment
    check = assignment.expected_answer
    asked = dict(zip(ANSWER_FIELDS, check, strict=True)) if check and len(check) == 3 else None
    return jsonify(
        {
            "clip_id": assignment.stimulus.clip_id,
            "trial_index": assignment.trial_index,
            "total": shown.total,
            "minutes_left": shown.minutes_left,
            "duration_s": assignment.stimulus.duration_s,
            "panels": [{"panel": panel, "label": label} for panel, label in attention.PANEL_NAMES.items()],
            "sources": [{"url": url, "type": mime} for url, mime in media_sources(assignment)],
            "check": None if not check else "trap" if assignment.stimulus.attention_panel else "instructed",
            "instruction": shown.instruction,
            "instructed": asked,  # an instructed check's answers, which its instruction names; never a trap's
            "form": {
                "answer_url": url_for("api.answer"),
                "event_url": url_for("api.event"),
                "retry_url": url_for("api.retry"),
                "fields": [*ANSWER_FIELDS, "reason", "idempotency_key", "confirm_same"],
                "idempotency_key": shown.key,
                "csrf_token": generate_csrf(),
                "policy": shown.policy,
                "reason_max_chars": study().survey.reason_max_chars,
            },
        }
    )


ANSWER_FIELDS = ("most_natural", "least_natural", "interact")  # the answer's three questions, in order


@dataclass(frozen=True)
class ShownTrial:
    """What a trial shows, whether as its page or as data."""

    assignment: Assignment
    upcoming: list[Assignment]
    total: int
    minutes_left: int
    key: str  # the answer's idempotency key, new per page load
    policy: str  # most == least: allowed, asked to confirm, or refused
    instruction: str  # an attention check's instruction; empty on a normal trial


def _shown_trial(participant: Participant) -> ShownTrial:
    """The participant's current trial, stamped as started on its first GET (HEAD shows nothing, so starts nothing)."""
    assignment = store.current_assignment(db(), participant.id)
    assert assignment is not None
    if assignment.started_at is None and request.method == "GET":
        begin_write()
        store.stamp_started(db(), assignment.id, now())
        db().commit()
    upcoming = store.open_assignments(db(), participant.id)
    check = assignment.expected_answer
    trap = assignment.stimulus.attention_panel is not None
    left_s = sum(a.stimulus.duration_s + texts.ANSWER_OVERHEAD_S for a in upcoming if a.trial_index >= 0)
    left_s += texts.pages_s(study(), "after", sum(a.trial_index >= store.SOLO_INDEX for a in upcoming))
    return ShownTrial(
        assignment=assignment,
        upcoming=upcoming,
        total=store.trial_count(db(), participant.id),
        minutes_left=max(1, round(left_s / 60)),
        key=secrets.token_urlsafe(24),
        policy="allow" if check else study().survey.most_least_policy,
        instruction=attention.instruction(check, trap) if check else "",
    )


def clip_size(clip_id: str) -> tuple[int, int]:
    """A clip's native width and height (an instructed attention item shows the practice clip)."""
    shown = manifest()
    found = next((clip for clip in (*shown.clips, *shown.attention) if clip.clip_id == clip_id), shown.practice)
    return found.width, found.height


@bp.get("/media/<token>.<fmt>")
@accepts(path=MediaPath)
def media(token: str, fmt: str) -> Any:
    """A clip file of one of the participant's own assignments, by its per-assignment URL.

    The server believes an `ended` only after the whole clip was delivered, so
    it credits the bytes sent (survey_app.media): the app sends the file itself
    (with range support) or, in production, hands it to nginx (X-Accel-Redirect)
    or another server (X-Sendfile) after authorising it.
    """
    participant = current_participant()
    if participant is None:
        raise Rejected("forbidden", "no study session; please open the study link again")
    assignment = store.media_assignment(db(), participant, token)
    files = assignment.stimulus.media()
    if fmt not in files:
        raise Rejected("unknown", f"this video has no {fmt} file")
    relative = files[fmt]["file"]
    return private(send_clip(assignment, fmt, clip_path(relative), relative))


def clip_path(relative: str) -> Path:
    """A clip file of the stimuli folder, absolute; a missing one is logged and answered 410."""
    path = (config().stimuli_dir / relative).absolute()  # send_file would resolve a relative path against the package
    if not path.is_file():
        current_app.logger.error("clip file missing: %s (the manifest's stimuli folder changed under the server)", path)
        raise Rejected("gone", "this video is missing on the server; please tell the researchers")
    return path


def private(response: Response) -> Response:
    """A clip's response may be cached by the participant's browser only, never by a shared cache."""
    response.cache_control.public = False
    response.cache_control.private = True
    return response


@bp.get("/sample.<fmt>")
@accepts(path=SamplePath)
def sample(fmt: str) -> Any:
    """The practice clip for MTurk's preview: public, counted nowhere."""
    practice = manifest().practice
    sources = {source.format: source.path for source in practice.sources} or {"webm": practice.path}
    if fmt not in sources:
        raise Rejected("unknown", f"the sample video has no {fmt} file")
    relative = sources[fmt].resolve().relative_to(config().stimuli_dir.resolve()).as_posix()
    return private(send_uncounted(fmt, clip_path(relative), relative))
