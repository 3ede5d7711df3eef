"""The JSON endpoints the trial page posts to: playback events and answers.

An answer is acknowledged (HTTP 200) only after its transaction committed;
every refusal is a 4xx with a message and leaves the database unchanged.
"""

from __future__ import annotations

from typing import Any

from flask import Blueprint, jsonify, request, url_for

from survey_app import store
from survey_app.answers import Rejected, parse_answer
from survey_app.context import current_participant, db, study

bp = Blueprint("api", __name__, url_prefix="/api")

STATUS = {"unknown": 404, "forbidden": 403, "conflict": 409, "invalid": 400, "confirm": 422}


def refusal(err: Rejected) -> tuple[Any, int]:
    db().rollback()
    body = {"error": err.message, "kind": err.kind, "next": url_for("participant.entry")}
    return jsonify(body), STATUS[err.kind]


def _json() -> Any:
    payload = request.get_json(silent=True)
    if payload is None:
        raise Rejected("invalid", "send the request body as JSON (Content-Type: application/json)")
    return payload


def _participant() -> Any:
    participant = current_participant()
    if participant is None or participant.assigned_at is None:
        raise Rejected("forbidden", "no study session; please open the study link again")
    return participant


@bp.post("/event")
def event() -> Any:
    try:
        participant = _participant()
        payload = _json()
        media_time = payload.get("media_time_s")
        if media_time is not None and not isinstance(media_time, int | float):
            raise Rejected("invalid", "media_time_s must be a number")
        store.record_event(db(), participant, str(payload.get("clip_id", "")), str(payload.get("kind", "")), media_time)
        db().commit()
    except Rejected as err:
        return refusal(err)
    return jsonify({"ok": True})


@bp.post("/answer")
def answer() -> Any:
    try:
        participant = _participant()
        parsed = parse_answer(_json(), study().survey.reason_max_chars)
        ack = store.submit_answer(db(), participant, parsed, study().survey.most_least_policy)
    except Rejected as err:
        return refusal(err)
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
