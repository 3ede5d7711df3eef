"""Every refused POST says why and changes nothing (SQLite and PostgreSQL)."""

from __future__ import annotations

import httpx
from flask import Flask
from sqlalchemy import func, select

from survey_app.context import services
from survey_app.models import Event, TrialResponse
from survey_app.simulate import SOURCE
from tests.survey.conftest import participant_page_data


def counts(app: Flask) -> tuple[int, int]:
    with services(app).sessions() as session:
        return session.scalar(select(func.count(TrialResponse.id))), session.scalar(select(func.count(Event.id)))


def good_body(trial: dict[str, str]) -> dict[str, object]:
    return {
        "clip_id": trial["clip-id"],
        "idempotency_key": trial["key"],
        "most_natural": "L",
        "least_natural": "R",
        "interact": "L",
    }


def refused(app: Flask, send, status: int, message: str) -> None:
    before = counts(app)
    response = send()
    assert response.status_code == status, response.text
    assert message in response.json()["error"]
    assert counts(app) == before


def test_forged_clip_id(app, visitor) -> None:
    me = visitor()
    trial = me.start("bad-forged")
    me.watch(trial["clip-id"])
    refused(
        app,
        lambda: me.post_json("/api/answer", {**good_body(trial), "clip_id": "walk-nope-v9"}),
        404,
        "there is no clip 'walk-nope-v9'",
    )
    refused(
        app, lambda: me.post_json("/api/event", {"clip_id": "walk-nope-v9", "kind": "play"}), 404, "there is no clip"
    )
    refused(
        app,
        lambda: me.post_json("/api/event", {"clip_id": "../../etc/passwd", "kind": "play"}),
        400,
        "clip_id must be a clip id",
    )


def test_another_participants_assignment(app, visitor) -> None:
    me, other = visitor(), visitor()
    mine = me.start("bad-me")
    me.watch(mine["clip-id"])
    theirs = other.start("bad-other")
    # the same triad in the other panel-order variant is another participant's clip, never mine
    stem, variant = mine["clip-id"].rsplit("-v", 1)
    not_mine = f"{stem}-v{1 - int(variant)}"
    refused(
        app,
        lambda: me.post_json("/api/answer", {**good_body(mine), "clip_id": not_mine}),
        403,
        "is not assigned to you",
    )
    refused(
        app, lambda: me.post_json("/api/event", {"clip_id": not_mine, "kind": "ended"}), 403, "is not assigned to you"
    )
    their_video = SOURCE.search(other.request("GET", "/trial").text).group(1)
    assert me.request("GET", their_video).status_code == 404  # another participant's media URL is no one else's
    # their idempotency key cannot be replayed to read or overwrite their answer
    other.watch(theirs["clip-id"])
    assert other.post_json("/api/answer", good_body(theirs)).status_code == 200
    refused(
        app,
        lambda: me.post_json("/api/answer", {**good_body(mine), "idempotency_key": theirs["key"]}),
        403,
        "belongs to another participant",
    )


def test_missing_csrf_token(app, visitor) -> None:
    me = visitor()
    trial = me.start("bad-csrf")
    me.watch(trial["clip-id"])
    refused(app, lambda: me.http.post("/api/answer", json=good_body(trial)), 400, "security token is missing")
    bad = me.http.post("/api/answer", json=good_body(trial), headers={"X-CSRFToken": "forged"})
    assert bad.status_code == 400
    form = me.http.post("/consent", data={"consent": "accept"})
    assert form.status_code == 400 and "security token" in form.text and "Traceback" not in form.text


def test_oversized_body(app, visitor) -> None:
    me = visitor()
    trial = me.start("bad-big")
    me.watch(trial["clip-id"])
    huge = {**good_body(trial), "reason": "x" * 100_000}
    refused(app, lambda: me.post_json("/api/answer", huge), 413, "too large")


def test_invalid_choices_and_too_long_reason(app, visitor) -> None:
    me = visitor()
    trial = me.start("bad-choice")
    me.watch(trial["clip-id"])
    refused(
        app,
        lambda: me.post_json("/api/answer", {**good_body(trial), "most_natural": "Left"}),
        400,
        "most_natural must be one of 'L', 'M' or 'R', not 'Left'",
    )
    refused(
        app,
        lambda: me.post_json("/api/answer", {**good_body(trial), "reason": "y" * 1001}),
        400,
        "at most 1000 are allowed",
    )
    refused(
        app,
        lambda: me.post_json("/api/event", {"clip_id": trial["clip-id"], "kind": "skip"}),
        400,
        "kind must be one of 'play', 'ended', 'pause', 'seek-blocked', 'ratechange', 'error', 'stalled' "
        "or 'waiting', not 'skip'",
    )
    refused(
        app,
        lambda: me.request("POST", "/api/answer", content=b"not json", headers={"X-CSRFToken": me.csrf}),
        400,
        "as JSON",
    )


def test_answer_before_the_clip_ended_is_refused(app, visitor) -> None:
    me = visitor()
    trial = me.start("bad-early")
    refused(app, lambda: me.post_json("/api/answer", good_body(trial)), 409, "watched to its end")


def test_answers_out_of_order_are_refused(app, visitor) -> None:
    me = visitor()
    me.start("bad-order")
    person_clips = ["walk-foot-stiffness", "walk-foot-time-real", "walk-stiffness-time-real"]
    current = participant_page_data(me.request("GET", "/trial").text)
    later = next(f"{c}{current['clip-id'][-3:]}" for c in person_clips if not current["clip-id"].startswith(c))
    me.post_json("/api/event", {"clip_id": later, "kind": "ended"})
    refused(
        app,
        lambda: me.post_json("/api/answer", {**good_body(current), "clip_id": later}),
        409,
        "not your current trial",
    )


def test_duplicate_posts_store_one_answer(app, visitor) -> None:
    me = visitor()
    trial = me.start("dup1")
    me.watch(trial["clip-id"])
    first = me.post_json("/api/answer", good_body(trial))
    assert first.status_code == 200 and not first.json()["replay"]
    before = counts(app)
    retry = me.post_json("/api/answer", {**good_body(trial), "most_natural": "M"})  # same key: the first answer stands
    assert retry.status_code == 200 and retry.json()["replay"]
    refused(
        app,
        lambda: me.post_json("/api/answer", {**good_body(trial), "idempotency_key": "z" * 32}),
        409,
        "already answered",
    )
    assert counts(app) == before


def test_no_session_cannot_post(app) -> None:
    with httpx.Client(transport=httpx.WSGITransport(app=app), base_url="http://testserver") as http:
        page = http.get("/admin/login")
        token = page.text.split('name="csrf-token" content="')[1].split('"')[0]
        body = {
            "clip_id": "practice",
            "idempotency_key": "k" * 32,
            "most_natural": "L",
            "least_natural": "R",
            "interact": "L",
        }
        response = http.post("/api/answer", json=body, headers={"X-CSRFToken": token})
    assert response.status_code == 403 and "no study session" in response.json()["error"]


def test_malformed_platform_id_gets_a_clear_page(visitor) -> None:
    page = visitor().enter(PROLIFIC_PID="<script>", STUDY_ID="S")
    assert page.status_code == 400 and "Invalid study link" in page.text and "PROLIFIC_PID must be" in page.text
    assert "<script>" not in page.text
