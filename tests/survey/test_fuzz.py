"""Hypothesis throws arbitrary input at every participant and admin endpoint, on SQLite and PostgreSQL.

Whatever arrives, the answer is never a 5xx, and a refusal (4xx) leaves every
table as it was. The only rows a refusal may write are the admin-login
throttle's, whose job is to count failed logins.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from urllib.parse import quote

import httpx
import pytest
from flask import Flask
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from survey_app import credentials
from survey_app.context import services
from tests.survey.conftest import Visitor, database_digest, participant_page_data

PASSWORD = "fuzzing is a fine admin secret"
EXAMPLES = int(os.environ.get("SPINESTUDY_FUZZ_EXAMPLES", "60"))  # more when hunting: SPINESTUDY_FUZZ_EXAMPLES=2000
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow], database=None)
LOGIN_TABLES = ("throttle", "login_attempt")

# Text as an attacker sends it: any code point, lone surrogates and NUL included, plus known troublemakers.
nasty_text = st.one_of(
    st.text(st.characters(exclude_categories=()), max_size=40),
    st.sampled_from(
        [
            "\x00",
            "\ud800",
            "x\n",
            '=HYPERLINK("http://x")',
            "-2+3",
            "@SUM(1)",
            "9" * 30,
            "L",
            "M",
            "R",
            "play",
            "ended",
            "practice",
            "walk-foot-stiffness-v0",
            "a" * 3000,
        ]
    ),
)
numbers = st.one_of(
    st.integers(),
    st.integers(min_value=2**31, max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
)
json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), numbers, nasty_text),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(nasty_text, children, max_size=4),
    max_leaves=10,
)
EVENT_FIELDS = {"clip_id": nasty_text, "kind": nasty_text, "media_time_s": json_values}
ANSWER_FIELDS = {
    "clip_id": nasty_text,
    "idempotency_key": nasty_text,
    "most_natural": nasty_text,
    "least_natural": nasty_text,
    "interact": nasty_text,
    "reason": nasty_text,
    "confirm_same": json_values,
}


def shaped(fields: dict[str, st.SearchStrategy]) -> st.SearchStrategy:
    """Objects with the endpoint's own field names (so validation is reached field by field) and strangers."""
    return st.fixed_dictionaries({}, optional={**fields, "extra": json_values}) | json_values


def raw_query(pairs: list[tuple[str, str]]) -> str:
    return "&".join(
        f"{quote(k.encode('utf-8', 'surrogatepass'))}={quote(v.encode('utf-8', 'surrogatepass'))}" for k, v in pairs
    )


query_pairs = st.lists(
    st.tuples(
        st.sampled_from(["PROLIFIC_PID", "STUDY_ID", "SESSION_ID", "workerId", "assignmentId", "hitId", "x"])
        | nasty_text,
        nasty_text,
    ),
    max_size=4,
)


@pytest.fixture(scope="module")
def fuzz_app(app: Flask) -> Flask:
    with services(app).sessions() as session:
        credentials.set_admin_password(session, PASSWORD)
    return app


@pytest.fixture(scope="module")
def people(fuzz_app: Flask) -> Iterator[dict[str, Visitor]]:
    """A participant mid-study, one before consent, a logged-in admin and a stranger, kept across examples."""

    def client() -> Visitor:
        http = httpx.Client(transport=httpx.WSGITransport(app=fuzz_app), base_url="http://testserver")
        return Visitor(http, retry_for_s=0, app=fuzz_app)

    made = {name: client() for name in ("participant", "pending", "admin", "stranger")}
    made["participant"].start("fuzz-participant")
    made["pending"].enter(PROLIFIC_PID="fuzz-pending", STUDY_ID="S")
    made["admin"].request("GET", "/admin/login")
    assert made["admin"].post_form("/admin/login", {"password": PASSWORD}).url.path == "/admin"
    made["stranger"].request("GET", "/admin/login")
    yield made
    for visitor in made.values():
        visitor.http.close()


def check(app: Flask, send, skip: tuple[str, ...] = ()) -> httpx.Response:
    before = database_digest(app, skip)
    response = send()
    assert response.status_code < 500, (
        response.get_data(as_text=True)[:500] if hasattr(response, "get_data") else response.text[:500]
    )
    if response.status_code >= 400:
        assert database_digest(app, skip) == before, f"a {response.status_code} changed the database"
    return response


def post_raw(me: Visitor, url: str, content: bytes, content_type: str = "application/json") -> httpx.Response:
    return me.http.post(url, content=content, headers={"Content-Type": content_type, "X-CSRFToken": me.csrf})


@FUZZ
@given(
    who=st.sampled_from(["participant", "stranger"]), url=st.sampled_from(["/api/event", "/api/answer"]), data=st.data()
)
def test_api_bodies(fuzz_app: Flask, people: dict[str, Visitor], who: str, url: str, data: st.DataObject) -> None:
    body = data.draw(shaped(EVENT_FIELDS if url.endswith("event") else ANSWER_FIELDS))
    me = people[who]
    check(fuzz_app, lambda: post_raw(me, url, json.dumps(body, allow_nan=True).encode()))


@FUZZ
@given(
    url=st.sampled_from(["/api/event", "/api/answer"]),
    content=st.binary(max_size=200)
    | st.sampled_from(
        [b"[" * 5000 + b"]" * 5000, b'{"clip_id": "\\ud800"}', b"\xff\xfe", b"null", b'"text"', b"1e999"]
    ),
    content_type=st.sampled_from(["application/json", "text/plain", "application/x-www-form-urlencoded", ""]),
)
def test_api_raw_bodies(
    fuzz_app: Flask, people: dict[str, Visitor], url: str, content: bytes, content_type: str
) -> None:
    check(fuzz_app, lambda: post_raw(people["participant"], url, content, content_type))


PAGES = [
    "/",
    "/consent",
    "/screen",
    "/screenout",
    "/instructions",
    "/start-practice",
    "/trial",
    "/complete",
    "/admin",
    "/admin/login",
    "/admin/export.csv",
    "/admin/export.parquet",
]


@FUZZ
@given(
    who=st.sampled_from(["participant", "pending", "admin", "stranger"]),
    page=st.sampled_from(PAGES),
    pairs=query_pairs,
    method=st.sampled_from(["GET", "HEAD"]),
)
def test_pages_with_any_query(
    fuzz_app: Flask, people: dict[str, Visitor], who: str, page: str, pairs: list[tuple[str, str]], method: str
) -> None:
    me = people[who]
    check(fuzz_app, lambda: me.http.request(method, f"{page}?{raw_query(pairs)}" if pairs else page))


@FUZZ
@given(
    who=st.sampled_from(["participant", "pending", "admin", "stranger"]),
    page=st.sampled_from(["/consent", "/screen", "/admin/login", "/admin/logout"]),
    fields=st.lists(
        st.tuples(st.sampled_from(["consent", "width", "height", "password"]) | nasty_text, nasty_text), max_size=3
    ),
)
def test_forms(fuzz_app: Flask, people: dict[str, Visitor], who: str, page: str, fields: list[tuple[str, str]]) -> None:
    me = people[who]
    if page == "/admin/logout" and who == "admin":
        return  # a successful logout would end the admin's session for the other examples
    content = raw_query([*fields, ("csrf_token", me.csrf)]).encode()
    skip = LOGIN_TABLES if page == "/admin/login" else ()
    check(fuzz_app, lambda: post_raw(me, page, content, "application/x-www-form-urlencoded"), skip)


@FUZZ
@given(
    who=st.sampled_from(["participant", "admin", "stranger"]),
    segment=nasty_text,
    prefix=st.sampled_from(["/media/", "/admin/export."]),
)
def test_path_segments(fuzz_app: Flask, people: dict[str, Visitor], who: str, segment: str, prefix: str) -> None:
    # Werkzeug's own client: httpx's WSGI transport puts non-Latin-1 paths into the environ, which no server does.
    client = fuzz_app.test_client()
    client.set_cookie("session", people[who].http.cookies.get("session", ""))
    path = prefix + quote(segment.encode("utf-8", "surrogatepass"), safe="")

    def send():  # read and close the body: a streamed clip would otherwise keep its file open
        response = client.get(path)
        response.get_data()
        response.close()
        return response

    check(fuzz_app, send)


def test_the_fuzzed_participant_still_works(fuzz_app: Flask, people: dict[str, Visitor]) -> None:
    """After all that, the participant's session and the admin's still do their jobs."""
    page = people["participant"].request("GET", "/trial")
    assert page.status_code == 200 or page.url.path == "/complete"
    if page.url.path == "/trial":
        assert participant_page_data(page.text)["clip-id"]
    assert people["admin"].request("GET", "/admin/export.csv").status_code == 200
