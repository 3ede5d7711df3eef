"""The participant's pages: entry, consent, screen check, instructions, trials, completion.

Every page first asks `next_step` where this participant should be, so a
reload, the back button or a browser restart always lands on the right page.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from datetime import timedelta
from typing import Any

from flask import Blueprint, current_app, g, redirect, render_template, request, send_file, session, url_for
from sqlalchemy.exc import IntegrityError
from werkzeug.wrappers import Response

from survey_app import store
from survey_app.context import begin_write, config, current_participant, db, manifest, study, study_id
from survey_app.device import browser_family, device_class
from survey_app.inputs import ConsentForm, EntryQuery, MediaPath, Rejected, ScreenForm, accepts
from survey_app.models import Participant
from survey_app.store import PRACTICE_INDEX, Identity

bp = Blueprint("participant", __name__)

MTURK_PREVIEW = "ASSIGNMENT_ID_NOT_AVAILABLE"
LINK_NEEDED = "Please open the study from your recruiting platform's link; if you had started, you continue where you left off."


def identity_from_args(args: EntryQuery) -> Identity | None:
    """The recruiting platform's ids from the entry URL; None when there are none."""
    if args.PROLIFIC_PID is not None:
        if args.STUDY_ID is None:
            raise Rejected("invalid", "the link's STUDY_ID is missing; please use the link from the study page")
        return Identity("prolific", args.PROLIFIC_PID, args.STUDY_ID, args.SESSION_ID or "")
    if args.workerId is not None:
        return Identity("mturk", args.workerId, args.hitId or "", args.assignmentId or "")
    if args.STUDY_ID or args.SESSION_ID or args.hitId or args.assignmentId:
        raise Rejected("invalid", "the link lacks the participant id (PROLIFIC_PID or workerId); please use the link from the study page")
    return None


def next_step(participant: Participant | None) -> str:
    if participant is None:
        return url_for(".consent") if "pending" in session else url_for(".entry")
    if participant.consent == "declined":
        return url_for(".screenout")
    if participant.completed_at is not None:
        return url_for(".complete")
    if participant.assigned_at is None:
        return url_for(".screen")
    current = store.current_assignment(db(), participant.id)
    if current is not None and current.trial_index == PRACTICE_INDEX and current.started_at is None:
        return url_for(".instructions")
    return url_for(".trial")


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
    if args.assignmentId == MTURK_PREVIEW:
        return _page(200, "Preview", "Please accept the HIT to take part in the study.")
    try:
        identity = identity_from_args(args)
    except Rejected as err:
        return _page(400, "Invalid study link", err.message)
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
        return redirect(url_for(".consent"))
    if existing.platform_study_id != identity.platform_study_id:
        session.pop("participant", None)
        return _page(403, "Another study", "This id took part through another study link; please use the link you started with.")
    if existing.completed_at is not None:
        return _page(403, "Already completed", "You have already completed this study. Thank you for taking part!")
    session["participant"] = existing.id  # recovered by platform id + study id, whatever happened to the old cookie
    return redirect(next_step(existing))


def address_scope() -> str:
    """The entry throttle's key for this client address: keyed-hashed, so no address is stored."""
    key = current_app.config["SECRET_KEY"].encode()
    digest = hmac.new(key, (request.remote_addr or "unknown").encode(), hashlib.sha256).hexdigest()
    return f"entry:{digest[:32]}"


@bp.route("/consent", methods=["GET", "POST"])
@accepts(form=ConsentForm)
def consent() -> Any:
    pending = session.get("pending")
    if pending is None:
        return redirect(next_step(current_participant()))
    if request.method != "POST":
        return render_template("consent.html", consent_text=study().survey.consent_text)
    form: ConsentForm = g.form
    identity = Identity(**pending)
    settings = study().survey
    try:
        if settings.entry_limit_per_address and not config().demo:
            window = timedelta(minutes=settings.entry_limit_window_min)
            store.count_entry(db(), address_scope(), settings.entry_limit_per_address, window)
        participant = store.add_participant(db(), study_id(), identity, "given" if form.consent == "accept" else "declined")
        db().commit()
    except IntegrityError:  # the same person consented in another tab a moment ago
        db().rollback()
        participant = store.find_participant(db(), study_id(), identity)
        if participant is None:
            raise
    session.pop("pending")
    session["participant"] = participant.id
    return redirect(next_step(participant))


@bp.get("/screenout")
@accepts()
def screenout() -> Any:
    participant = current_participant()
    if participant is None or participant.consent != "declined":
        return redirect(next_step(participant))
    return _page(
        200, "Thank you", "You chose not to take part. Nothing but your choice was recorded.", study().survey.screenout_code
    )


def required_screen() -> tuple[int, int]:
    """The window needed to show the three panels at full width (and the config's floor)."""
    widest = max(clip.width for clip in (manifest().practice, *manifest().clips))
    tallest = max(clip.height for clip in (manifest().practice, *manifest().clips))
    settings = study().survey
    return max(settings.min_screen_width_px, widest), max(settings.min_screen_height_px, tallest)


@bp.route("/screen", methods=["GET", "POST"])
@accepts(form=ScreenForm)
def screen() -> Any:
    participant = current_participant()
    if (elsewhere := _elsewhere(participant)) is not None:
        return elsewhere
    assert participant is not None
    need_w, need_h = required_screen()
    if request.method != "POST":
        return render_template("screen.html", need_w=need_w, need_h=need_h)
    width, height = g.form.width, g.form.height
    agent = request.headers.get("User-Agent", "")[:1000]
    store.record_screen(db(), participant, width, height, browser_family(agent), device_class(agent))
    if width < need_w or height < need_h:
        db().commit()
        return render_template("too_small.html", width=width, height=height, need_w=need_w, need_h=need_h)
    store.assign(db(), participant)
    db().commit()
    return redirect(next_step(participant))


@bp.get("/instructions")
@accepts()
def instructions() -> Any:
    participant = current_participant()
    if (elsewhere := _elsewhere(participant)) is not None:
        return elsewhere
    return render_template("instructions.html", trials=len(manifest().clips_for_variant(0)))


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
        store.stamp_started(db(), practice.id)
        db().commit()
    return redirect(url_for(".trial"))


@bp.get("/trial")
@accepts()
def trial() -> Any:
    participant = current_participant()
    if (elsewhere := _elsewhere(participant)) is not None:
        return elsewhere
    assert participant is not None
    assignment = store.current_assignment(db(), participant.id)
    assert assignment is not None
    if assignment.started_at is None and request.method == "GET":  # HEAD shows nothing, so starts nothing
        begin_write()
        store.stamp_started(db(), assignment.id)
        db().commit()
    return render_template(
        "trial.html",
        assignment=assignment,
        clip=assignment.stimulus,
        total=store.trial_count(db(), participant.id),
        key=secrets.token_urlsafe(24),
        policy=study().survey.most_least_policy,
        reason_max=study().survey.reason_max_chars,
    )


@bp.get("/complete")
@accepts()
def complete() -> Any:
    participant = current_participant()
    if (elsewhere := _elsewhere(participant)) is not None:
        return elsewhere
    settings = study().survey
    url = settings.completion_url.format(code=settings.completion_code) if settings.completion_url else ""
    return render_template("complete.html", code=settings.completion_code, url=url)


@bp.get("/media/<clip_id>")
@accepts(path=MediaPath)
def media(clip_id: str) -> Any:
    """A clip of the participant's own assignment, with HTTP range support for seeking players."""
    participant = current_participant()
    if participant is None:
        raise Rejected("forbidden", "no study session; please open the study link again")
    try:
        assignment = store.assignment_for_clip(db(), participant, clip_id)
    except Rejected:
        raise Rejected("unknown", "there is no such video for you") from None
    path = config().stimuli_dir / assignment.stimulus.file
    if not path.is_file():
        current_app.logger.error("clip file missing: %s (the manifest's stimuli folder changed under the server)", path)
        raise Rejected("gone", "this video is missing on the server; please tell the researchers")
    return send_file(path, mimetype="video/webm", conditional=True, max_age=3600)
