"""Watching is proven by the bytes actually delivered: every kind of media request, on both databases.

Each request kind an attacker tried on main (several ranges, an unsatisfiable
range, a unit other than bytes, a 304, a HEAD, the same half twice, a
connection closed after the headers) is sent for a participant's own clip, and
the credit the server gave is checked against what was sent, for the app
sending the file and for nginx sending it (X-Accel-Redirect).
"""

from __future__ import annotations

import os
import shutil
import socket
import struct
import time
from collections.abc import Iterator
from datetime import timedelta
from email.utils import format_datetime

import httpx
import pytest
from flask import Flask
from sqlalchemy import select

from survey_app import store
from survey_app.app import create_app
from survey_app.byteranges import covered, proxy_range
from survey_app.config import SurveyConfig
from survey_app.context import services
from survey_app.models import Assignment, MediaDelivery, Participant, utcnow
from survey_app.simulate import SOURCE
from tests.survey.conftest import Server, Visitor, participant_page_data

# --- the arithmetic, by hand --------------------------------------------------------------------


def test_the_union_of_ranges_counts_a_byte_sent_twice_once() -> None:
    assert covered([]) == 0
    assert covered([(0, 500), (0, 500)]) == 500  # the same half twice: half
    assert covered([(0, 500), (500, 1000)]) == 1000  # two halves: the whole
    assert covered([(100, 300), (0, 150), (250, 400), (900, 1000)]) == 400 + 100  # [0, 400) and [900, 1000)
    assert covered([(0, 1000), (10, 20)]) == 1000


@pytest.mark.parametrize(
    ("headers", "expected"),
    [
        ({}, (0, 1000)),
        ({"Range": "bytes=0-499"}, (0, 500)),
        ({"Range": "bytes=500-"}, (500, 1000)),
        ({"Range": "bytes=-100"}, (900, 1000)),
        ({"Range": "bytes=0-99999"}, (0, 1000)),  # clipped to the file, as nginx does
        ({"Range": "bytes=0-0,1-1"}, None),  # several ranges
        ({"Range": "bytes=999999999-"}, None),  # unsatisfiable: 416
        ({"Range": "items=0-1"}, None),  # not bytes
        ({"Range": "bytes=5-2"}, None),  # malformed
        ({"If-Modified-Since": "Tue, 01 Jan 2036 00:00:00 GMT"}, None),  # may be a 304
        ({"If-None-Match": '"abc"'}, None),
        ({"Range": "bytes=0-99", "If-Range": '"old"'}, (0, 100)),  # the range, or the whole file which holds it
    ],
)
def test_what_nginx_is_told_to_send(headers: dict[str, str], expected: tuple[int, int] | None) -> None:
    assert proxy_range(headers, 1000) == expected


# --- each request kind, the app sending and nginx sending, both databases ----------------------


@pytest.fixture(scope="module")
def proxied_app(survey_config: SurveyConfig) -> Iterator[Flask]:
    """A second app on the same database whose clips nginx sends (X-Accel-Redirect)."""
    app = create_app(
        SurveyConfig(
            survey_config.database_url,
            survey_config.stimuli_dir,
            survey_config.study_file,
            media_sender="x-accel-redirect",
        )
    )
    yield app
    services(app).engine.dispose()


def started(app: Flask, pid: str) -> tuple[Visitor, str, str]:
    """A participant on the practice trial: (visitor, clip id, the clip's WebM URL)."""
    me = Visitor(httpx.Client(transport=httpx.WSGITransport(app=app), base_url="http://testserver"), 0, app=app)
    me.consent_and_check_screen(PROLIFIC_PID=pid, STUDY_ID="S", SESSION_ID="X")
    me.request("GET", "/start-practice")
    page = me.request("GET", "/trial").text
    return me, participant_page_data(page)["clip-id"], SOURCE.search(page).group(1)  # type: ignore[union-attr]


def credit(app: Flask, pid: str) -> store.Delivered:
    with services(app).read_sessions() as session:
        person = session.scalars(select(Participant).filter_by(participant_key=pid)).one()
        current = store.current_assignment(session, person.id)
        assert current is not None
        return store.delivered(session, current.id, utcnow() + timedelta(days=1))


def ended_after_watching(app: Flask, me: Visitor, clip_id: str) -> httpx.Response:
    assert me.post_json("/api/event", {"clip_id": clip_id, "kind": "play", "media_time_s": 0.0}).status_code == 200
    services(app).clock.advance(2.0)  # the whole 2 s clip's time
    return me.post_json("/api/event", {"clip_id": clip_id, "kind": "ended", "media_time_s": 2.0})


FUTURE = format_datetime(utcnow() + timedelta(days=365), usegmt=True)
HALF = "bytes=0-{half}"
# kind: (requests as (method, headers), the app's statuses, credited share of the file: 0, "half", 1)
KINDS = {
    "multi-range": ([("GET", {"Range": "bytes=0-0,1-1"})], [416], 0),
    "unsatisfiable": ([("GET", {"Range": "bytes=999999999-"})], [416], 0),
    "not-bytes": ([("GET", {"Range": "items=0-1"})], [416], 0),
    "not-modified": ([("GET", {"If-Modified-Since": FUTURE})], [304], 0),
    "head": ([("HEAD", {})], [200], 0),
    "same-half-twice": ([("GET", {"Range": HALF}), ("GET", {"Range": HALF})], [206, 206], "half"),
    "two-halves": ([("GET", {"Range": HALF}), ("GET", {"Range": "bytes={rest}-"})], [206, 206], 1),
    "whole": ([("GET", {})], [200], 1),
}


@pytest.mark.parametrize("sender", ["app", "x-accel-redirect"])
@pytest.mark.parametrize("kind", list(KINDS))
def test_each_request_kind_credits_only_what_was_sent(app: Flask, proxied_app: Flask, sender: str, kind: str) -> None:
    serving = app if sender == "app" else proxied_app
    pid = f"kind-{kind}-{sender}-{os.urandom(3).hex()}"
    me, clip_id, url = started(serving, pid)
    size = (services(serving).config.stimuli_dir / "clips" / f"{clip_id}.webm").stat().st_size
    requests, statuses, share = KINDS[kind]
    half = size // 2
    for (method, headers), status in zip(requests, statuses, strict=True):
        filled = {name: value.format(half=half - 1, rest=half) for name, value in headers.items()}
        response = me.request(method, url, headers=filled)
        if sender == "app":
            assert response.status_code == status, response.text[:200]
        else:  # the app answers with the redirect; nginx would then send (or refuse) the bytes
            assert response.status_code == 200 and "X-Accel-Redirect" in response.headers
    got = credit(serving, pid)
    expected = {0: 0, "half": half, 1: size}[share]
    assert got.bytes == expected and got.whole == (share == 1)
    answer = ended_after_watching(serving, me, clip_id)
    if share == 1:
        assert answer.status_code == 200
    else:
        assert answer.status_code == 409 and answer.json()["kind"] == "unwatched"
        assert "did not load" in answer.json()["error"] and answer.json()["retry"]


# --- a connection closed right after the headers, against gunicorn -----------------------------

LARGE_CLIP_BYTES = 16 * 1024 * 1024  # far more than the kernel's socket buffers take before the client closes


@pytest.fixture(scope="module")
def large_server(survey_config: SurveyConfig, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """gunicorn serving stimuli whose practice clip is a 16 MiB file (its bytes are never decoded here)."""
    copy = tmp_path_factory.mktemp("large") / "stimuli"
    shutil.copytree(survey_config.stimuli_dir, copy)
    (copy / "clips" / "practice.webm").write_bytes(os.urandom(LARGE_CLIP_BYTES))
    running = Server(SurveyConfig(survey_config.database_url, copy, copy / "study.toml"), workers=1, threads=2)
    running.start()
    yield running
    running.stop()


def closed_after_headers(server: Server, url: str, cookie: str) -> bytes:
    """GET the clip, read the response's headers, then reset the connection without reading the body."""
    with socket.socket() as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connecting: a small window
        sock.connect(("127.0.0.1", server.port))
        sock.sendall(f"GET {url} HTTP/1.1\r\nHost: 127.0.0.1\r\nCookie: {cookie}\r\n\r\n".encode())
        head = b""
        while b"\r\n\r\n" not in head:
            head += sock.recv(1)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # RST, not a clean FIN
    return head


def closed_delivery(app_sessions, pid: str) -> MediaDelivery:  # type: ignore[no-untyped-def]
    """The participant's delivery row once the server has closed it (it notices the reset on its next write)."""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        with app_sessions() as session:
            person = session.scalars(select(Participant).filter_by(participant_key=pid)).one()
            ids = select(Assignment.id).where(Assignment.participant_id == person.id)
            rows = list(session.scalars(select(MediaDelivery).where(MediaDelivery.assignment_id.in_(ids))))
            if rows and all(row.closed_at is not None for row in rows):
                assert len(rows) == 1
                return rows[0]
        time.sleep(0.05)  # polling for the server's write, not passing time
    raise AssertionError("the delivery was never closed")


@pytest.mark.slow
def test_a_connection_closed_after_the_headers_is_credited_only_what_its_socket_took(
    app: Flask, large_server: Server
) -> None:
    pid = f"closer-{os.urandom(3).hex()}"
    with httpx.Client(base_url=large_server.url) as http:
        me = Visitor(http, retry_for_s=30)
        me.consent_and_check_screen(PROLIFIC_PID=pid, STUDY_ID="S", SESSION_ID="X")
        me.request("GET", "/start-practice")
        page = me.request("GET", "/trial").text
        clip_id, url = participant_page_data(page)["clip-id"], SOURCE.search(page).group(1)  # type: ignore[union-attr]
        cookie = "; ".join(f"{name}={value}" for name, value in http.cookies.items())
        head = closed_after_headers(large_server, url, cookie)
        assert head.startswith(b"HTTP/1.1 200") and f"Content-Length: {LARGE_CLIP_BYTES}".encode() in head
        row = closed_delivery(services(app).read_sessions, pid)
        sent = (row.end_byte or 0) - row.first_byte
        assert row.size == LARGE_CLIP_BYTES and sent < LARGE_CLIP_BYTES // 4, sent  # what the buffers took, at most
        assert me.post_json("/api/event", {"clip_id": clip_id, "kind": "play", "media_time_s": 0.0}).status_code == 200
        with services(app).sessions() as session:  # the watch time passed: rewind the play
            person = session.scalars(select(Participant).filter_by(participant_key=pid)).one()
            current = store.current_assignment(session, person.id)
            assert current is not None and current.play_started_at is not None
            current.play_started_at -= timedelta(seconds=10)
            session.commit()
        refused = me.post_json("/api/event", {"clip_id": clip_id, "kind": "ended", "media_time_s": 2.0})
        assert refused.status_code == 409 and "did not load" in refused.json()["error"]
        whole = me.request("GET", url)
        assert len(whole.content) == LARGE_CLIP_BYTES
        accepted = me.post_json("/api/event", {"clip_id": clip_id, "kind": "ended", "media_time_s": 2.0})
        while accepted.status_code == 409 and accepted.json()["kind"] == "loading":  # the close is being credited
            time.sleep(accepted.json()["wait_s"])
            accepted = me.post_json("/api/event", {"clip_id": clip_id, "kind": "ended", "media_time_s": 2.0})
        assert accepted.status_code == 200, accepted.text


# --- bad input to what this adds ---------------------------------------------------------------


@pytest.mark.parametrize("skew", ["soon", "nan", "inf", "90000", ""])
def test_a_clock_skew_that_is_not_seconds_within_a_day_is_refused_in_one_line(
    monkeypatch: pytest.MonkeyPatch, skew: str
) -> None:
    from spinestudy.errors import SpineStudyError

    monkeypatch.setenv("SPINESTUDY_CLOCK_SKEW_S", skew)
    with pytest.raises(SpineStudyError, match=r"^SPINESTUDY_CLOCK_SKEW_S must be seconds \(within a day\), not "):
        SurveyConfig.from_env()


def test_a_retry_is_refused_for_anything_but_the_current_shown_trial(app: Flask) -> None:
    me, clip_id, _url = started(app, f"retry-bad-{os.urandom(3).hex()}")
    assert me.post_json("/api/retry", {"clip_id": clip_id, "extra": 1}).status_code == 400
    assert me.post_json("/api/retry", {"clip_id": "no-such-clip"}).status_code == 404
    assert me.post_json("/api/retry", {}).status_code == 400
    later = next(c for c in ("walk-foot-stiffness-v0", "walk-foot-stiffness-v1") if c != clip_id)
    assert me.post_json("/api/retry", {"clip_id": later}).status_code in (403, 409)  # not assigned, or not current
    stranger = Visitor(httpx.Client(transport=httpx.WSGITransport(app=app), base_url="http://testserver"), 0, app=app)
    assert stranger.post_json("/api/retry", {"clip_id": clip_id}).status_code in (400, 403)  # no session, no CSRF
    assert me.post_json("/api/retry", {"clip_id": clip_id}).status_code == 200
