"""The JSON endpoints the trial page posts to: playback events and answers.

An answer is acknowledged (HTTP 200) only after its transaction committed;
every refusal is a 4xx with a message and leaves the database unchanged
(survey_app.errors renders `Rejected` and rolls the session back).
"""

from __future__ import annotations

from typing import Any

from flask import Blueprint, g, jsonify, url_for

from survey_app import store
from survey_app.context import current_participant, db, study
from survey_app.inputs import Answer, EventBody, Rejected, accepts, limit_reason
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
    store.record_event(db(), participant, body.clip_id, body.kind, body.media_time_s, study().survey.max_events_per_trial)
    db().commit()
    return jsonify({"ok": True})


@bp.post("/answer")
@accepts(body=Answer)
def answer() -> Any:
    participant = _participant()
    parsed = limit_reason(g.body, study().survey.reason_max_chars)
    ack = store.submit_answer(db(), participant, parsed, study().survey.most_least_policy)
    return jsonify(
        {
            "ok": True,
            "clip_id": ack.clip_id,
            "trial_index": ack.trial_index,
            "replay": ack.replay,
            "completed": ack.completed,
            "next": url_for("participant.complete" if ack.completed else "participant.trial"),
        }
    )
