"""The JSON endpoints the trial page posts to: playback events, problems, retries and answers.

An answer is acknowledged (HTTP 200) only after its transaction committed;
every refusal is a 4xx with a message and leaves the database unchanged
(survey_app.errors renders `Rejected` and rolls the session back).
"""

from __future__ import annotations

from typing import Any

from flask import Blueprint, g, jsonify, url_for

from spinestudy.questionnaires import asked_after
from survey_app import store
from survey_app.context import current_participant, db, now, study
from survey_app.inputs import Answer, EventBody, ProblemBody, Rejected, RetryBody, accepts, limit_reason
from survey_app.models import Participant

bp = Blueprint("api", __name__, url_prefix="/api")


def _participant() -> Participant:
    participant = current_participant()
    if participant is None or participant.assigned_at is None:
        raise Rejected("forbidden", "no study session; please open the study link again")
    return participant


@bp.post("/event")
@accepts(body=EventBody)
def event() -> Any:
    participant = _participant()
    body: EventBody = g.body
    settings = study().survey
    rules = store.WatchRules(settings.max_events_per_trial, settings.min_watch_fraction)
    store.record_event(db(), participant, body.clip_id, body.kind, body.media_time_s, rules, now())
    db().commit()
    return jsonify({"ok": True})


@bp.post("/problem")
@accepts(body=ProblemBody)
def problem() -> Any:
    """The page could not play the clip (errors, or stuck buffering): the technical-problem ending, if earned.

    The page's reason is only what it saw; the server decides from what it
    delivered and the failures and stalls it was told of (`store.report_problem`).
    """
    participant = _participant()
    body: ProblemBody = g.body
    settings = study().survey
    rules = store.ProblemRules(settings.max_playback_failures, settings.max_stall_s)
    store.report_problem(db(), participant, body.clip_id, rules, now())
    db().commit()
    return jsonify({"ok": True, "next": url_for("participant.ending_technical_problem")})


@bp.post("/retry")
@accepts(body=RetryBody)
def retry() -> Any:
    """The way on from any limit: watch the current trial again, its limits counted afresh."""
    participant = _participant()
    body: RetryBody = g.body
    store.retry_trial(db(), participant, body.clip_id, now())
    db().commit()
    return jsonify({"ok": True, "next": url_for("participant.trial")})


@bp.post("/answer")
@accepts(body=Answer)
def answer() -> Any:
    participant = _participant()
    settings = study().survey
    parsed = limit_reason(g.body, settings.reason_max_chars)
    rules = store.AnswerRules(
        settings.most_least_policy, settings.attention.fail_limit, asked_after(settings.questionnaires)
    )
    ack = store.submit_answer(db(), participant, parsed, rules, now())
    if ack.ended:
        target = url_for("participant.ending_failed_attention")
    else:
        target = url_for("participant.ending_completed" if ack.completed else "participant.trial")
    return jsonify(
        {
            "ok": True,
            "clip_id": ack.clip_id,
            "trial_index": ack.trial_index,
            "replay": ack.replay,
            "completed": ack.completed,
            "ended": ack.ended,
            "next": target,
        }
    )
