"""The participant flow on the real app and database (SQLite and PostgreSQL)."""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import pytest
from flask import Flask
from sqlalchemy import select

from survey_app.context import services
from survey_app.models import Assignment, Event, Participant, TrialResponse
from survey_app.simulate import SOURCE
from tests.survey.conftest import VARIANTS, participant_page_data

MOBILE_UA = "Mozilla/5.0 (iPhone; CPU iPhone OS 17_0 like Mac OS X) AppleWebKit/605.1.15 Mobile/15E148 Safari/604.1"
IPAD_UA = (
    "Mozilla/5.0 (iPad; CPU OS 17_0 like Mac OS X) AppleWebKit/605.1.15 (KHTML, like Gecko) "
    "Version/17.0 Mobile/15E148 Safari/604.1"
)
MAC_SAFARI_UA = (
    "Mozilla/5.0 (Macintosh; Intel Mac OS X 10_15_7) AppleWebKit/605.1.15 (KHTML, like Gecko) "
    "Version/17.0 Safari/605.1.15"
)


def rows(app: Flask, model: type, **where: object) -> list:
    with services(app).sessions() as session:
        return list(session.scalars(select(model).filter_by(**where)))


def participant(app: Flask, key: str) -> Participant:
    (found,) = rows(app, Participant, participant_key=key)
    return found


def test_consent_page_shows_the_configured_text(visitor) -> None:
    me = visitor()
    assert me.enter(PROLIFIC_PID="consent1", STUDY_ID="S", SESSION_ID="X").url.path == "/screen"
    assert me.request("GET", "/consent").url.path == "/screen"  # no consent before the screen check
    page = me.screen()
    assert page.url.path == "/consent"
    assert "Test consent: you will watch short robot videos." in page.text
    assert "<p>Second paragraph.</p>" in page.text


def test_declining_records_only_the_refusal_and_shows_the_screenout_code(app, visitor) -> None:
    me = visitor()
    me.enter(PROLIFIC_PID="decliner", STUDY_ID="S", SESSION_ID="X")
    me.screen()
    page = me.post_form("/consent", {"consent": "decline"})
    assert page.url.path == "/screenout" and "TEST-OUT-7" in page.text
    person = participant(app, "decliner")
    assert person.consent == "declined"
    assert (person.browser, person.screen_width, person.variant, person.assigned_at) == (None, None, None, None)
    assert rows(app, Assignment, participant_id=person.id) == []
    assert "TEST-OUT-7" in visitor().enter(PROLIFIC_PID="decliner", STUDY_ID="S").text


def test_too_small_screens_are_refused_with_an_explanation(app, visitor) -> None:
    me = visitor()
    me.enter(PROLIFIC_PID="small1", STUDY_ID="S", SESSION_ID="X")
    page = me.screen(700, 500)
    assert "at least 800 × 600 pixels" in page.text and "yours is 700 × 500" in page.text
    assert rows(app, Participant, participant_key="small1") == []  # nothing stored while they may still resize
    assert me.request("GET", "/trial").url.path == "/screen"  # no way round the check
    assert me.request("GET", "/consent").url.path == "/screen"
    left = me.post_form("/screen/leave", {})
    assert left.url.path == "/screened-out" and "SPINE-SCREENOUT" in left.text and "too small" in left.text
    assert "enter it on your recruiting platform" in left.text  # no URL: the page says what to do with the code
    person = participant(app, "small1")
    assert (person.ended_reason, person.consent, person.screen_width, person.device_class, person.browser) == (
        "screened-out:small-screen",
        "not-asked",
        700,
        "desktop",
        "chrome",
    )


@pytest.mark.parametrize(
    ("pid", "agent", "pointer", "kind"),
    [
        ("phone1", MOBILE_UA, "coarse", "mobile"),
        ("ipad1", IPAD_UA, "coarse", "tablet"),
        ("ipad-desktop-mode", MAC_SAFARI_UA, "coarse", "tablet"),  # iPadOS says Macintosh; the pointer tells
    ],
)
def test_phones_and_tablets_are_screened_out_with_the_code(
    app, visitor, pid: str, agent: str, pointer: str, kind: str
) -> None:
    me = visitor(user_agent=agent)
    me.enter(PROLIFIC_PID=pid, STUDY_ID="S", SESSION_ID="X")
    page = me.screen(1024, 1366, pointer)  # an iPad's size passes
    assert page.url.path == "/screened-out" and "SPINE-SCREENOUT" in page.text  # never asked to consent
    person = participant(app, pid)
    assert (person.device_class, person.ended_reason, person.assigned_at, person.consent) == (
        kind,
        f"screened-out:{kind}",
        None,
        "not-asked",
    )
    assert me.request("GET", "/trial").url.path == "/screened-out"


def test_whole_flow_practice_not_counted_order_stored_completion(app, visitor) -> None:
    me = visitor()
    page = me.consent_and_check_screen(PROLIFIC_PID="flow1", STUDY_ID="S", SESSION_ID="X")
    assert page.url.path == "/instructions"
    person = participant(app, "flow1")
    assert (person.browser, person.device_class) == ("chrome", "desktop")
    assignments = rows(app, Assignment, participant_id=person.id)
    assert sorted(a.trial_index for a in assignments) == [-1, 0, 1, 2]
    practice = me.request("GET", "/start-practice")
    assert "Practice video (not counted)" in practice.text
    assert me.answer().json()["trial_index"] == -1
    seen = []
    for _ in range(3):
        page = participant_page_data(me.request("GET", "/trial").text)
        seen.append(page["clip-id"])
        assert me.answer(reason="<script>alert(1)</script>").status_code == 200
    stored_order = [a.stimulus_id for a in sorted(assignments, key=lambda a: a.trial_index) if a.trial_index >= 0]
    answered = sorted(rows(app, TrialResponse, participant_id=person.id), key=lambda r: r.answered_at)
    assert [r.stimulus_id for r in answered[1:]] == stored_order  # shown in the stored order
    done = me.request("GET", "/")
    assert done.url.path == "/complete" and "TEST-DONE-42" in done.text
    assert participant(app, "flow1").completed_at is not None
    refused = visitor().enter(PROLIFIC_PID="flow1", STUDY_ID="S", SESSION_ID="Y")
    assert refused.status_code == 403 and "already completed" in refused.text


def test_returning_participant_resumes_at_the_same_trial_in_a_new_browser(visitor) -> None:
    first = visitor()
    trial = first.start("resume1")
    assert first.answer().status_code == 200
    where = participant_page_data(first.request("GET", "/trial").text)
    assert where["trial-index"] == "1" and where["clip-id"] != trial["clip-id"]
    again = visitor().enter(PROLIFIC_PID="resume1", STUDY_ID="S", SESSION_ID="X")  # no cookies: a browser restart
    assert again.url.path == "/trial"
    assert participant_page_data(again.text)["clip-id"] == where["clip-id"]


def test_playback_events_are_logged_with_server_times(app, visitor) -> None:
    me = visitor()
    trial = me.start("events1")
    me.watch(trial["clip-id"])
    me.watch(trial["clip-id"])
    assert me.answer().status_code == 200  # plays once more and ends before answering
    person = participant(app, "events1")
    (assignment,) = [a for a in rows(app, Assignment, participant_id=person.id) if a.trial_index == 0]
    kinds = [e.kind for e in sorted(rows(app, Event, assignment_id=assignment.id), key=lambda e: e.id)]
    assert [kind for kind in kinds if kind != "ended-refused"] == ["play", "ended"] * 3  # refused: too soon after play
    assert assignment.plays == 3 and assignment.first_ended_at is not None


def test_variants_stay_balanced_across_participants(app, visitor) -> None:
    for i in range(2 * VARIANTS):
        visitor().consent_and_check_screen(PROLIFIC_PID=f"balance{i}", STUDY_ID="S", SESSION_ID="X")
    counts = Counter(p.variant for p in rows(app, Participant) if p.variant is not None)
    assert max(counts.values()) - min(counts.values()) <= 1


def test_anonymous_entry_gets_a_generated_id(app, visitor) -> None:
    me = visitor()
    assert me.enter().url.path == "/screen"
    me.screen()
    me.post_form("/consent", {"consent": "accept"})
    anonymous = [p for p in rows(app, Participant) if p.platform == "anonymous"]
    assert len(anonymous) == 1 and anonymous[0].participant_key.startswith("anon-")


def test_mturk_ids_are_recorded(app, visitor) -> None:
    visitor().consent_and_check_screen(workerId="W123", assignmentId="A9", hitId="H5")
    person = participant(app, "W123")
    assert (person.platform, person.platform_study_id, person.platform_session_id) == ("mturk", "H5", "A9")


def test_video_is_served_as_webm_and_mp4_with_range_support(visitor, stimuli) -> None:
    me = visitor()
    trial = me.start("media1")
    page = me.request("GET", "/trial").text
    webm, mp4 = SOURCE.findall(page)[:2]  # then the next clip's, preloaded later
    assert trial["clip-id"] not in webm and webm.endswith(".webm") and mp4.endswith(".mp4")  # per-assignment URLs
    whole = me.request("GET", webm)
    assert whole.status_code == 200 and whole.headers["content-type"] == "video/webm"
    assert whole.headers["accept-ranges"] == "bytes" and "private" in whole.headers["cache-control"]
    assert whole.content == (stimuli / "clips" / f"{trial['clip-id']}.webm").read_bytes()
    other = me.request("GET", mp4)
    assert (
        other.headers["content-type"] == "video/mp4"
        and other.content == (stimuli / "clips" / f"{trial['clip-id']}.mp4").read_bytes()
    )
    part = me.request("GET", webm, headers={"Range": "bytes=10-29"})
    assert part.status_code == 206 and part.content == whole.content[10:30]
    assert part.headers["content-range"] == f"bytes 10-29/{len(whole.content)}"


def test_most_equals_least_is_confirmed_under_warn_and_recorded(app, visitor) -> None:
    me = visitor()
    me.start("same1")
    asked = me.answer(most="M", least="M")
    assert asked.status_code == 422 and "confirm" in asked.json()["error"]
    assert me.answer(most="M", least="M", confirm_same=True).status_code == 200
    (stored,) = [
        r for r in rows(app, TrialResponse, participant_id=participant(app, "same1").id) if r.most_natural == "M"
    ]
    assert stored.least_natural == "M" and stored.same_confirmed


def test_session_cookie_is_httponly_and_lax(visitor) -> None:
    page = visitor().enter(PROLIFIC_PID="cookie1", STUDY_ID="S", SESSION_ID="X")
    cookie = page.history[0].headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=Lax" in cookie and "Secure" not in cookie


def test_secret_key_is_generated_once_and_kept(app, survey_config) -> None:
    from survey_app.app import create_app

    key = app.config["SECRET_KEY"]
    assert len(key) == 64 and key != "dev"
    again = create_app(survey_config)
    assert again.config["SECRET_KEY"] == key
    services(again).engine.dispose()


@pytest.mark.parametrize("path", ["/trial", "/instructions", "/complete", "/screen"])
def test_pages_without_a_session_go_back_to_the_entry(visitor, path: str) -> None:
    assert visitor().request("GET", path).url.path in ("/screen", "/")  # anonymous here: entry, then the check


def test_secure_cookies_when_configured(survey_config) -> None:
    import httpx

    from survey_app.app import create_app

    secure = create_app(replace(survey_config, secure_cookies=True))
    with httpx.Client(transport=httpx.WSGITransport(app=secure), base_url="https://testserver") as http:
        cookie = http.get("/", params={"PROLIFIC_PID": "secure1"}).headers["set-cookie"]
    services(secure).engine.dispose()
    assert "Secure" in cookie and "HttpOnly" in cookie


def test_migrations_build_exactly_the_models_schema(app) -> None:
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    from survey_app.models import Base

    with services(app).engine.connect() as conn:
        drift = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    assert drift == []


def test_page_loads_do_not_wait_for_sqlite_writers(stimuli, tmp_path) -> None:
    """Another worker holding SQLite's write lock delays answers, never reading pages or videos."""
    import sqlite3

    import httpx

    from survey_app.app import create_app
    from survey_app.config import SurveyConfig
    from tests.survey.conftest import Visitor

    path = tmp_path / "locked.db"
    app = create_app(SurveyConfig(f"sqlite:///{path}", stimuli, stimuli / "study.toml"))
    with httpx.Client(transport=httpx.WSGITransport(app=app), base_url="http://t") as http:
        me = Visitor(http, retry_for_s=0, app=app)
        me.start("lock1")
        clip = SOURCE.search(me.request("GET", "/trial").text).group(1)
        me.request("GET", clip)  # the first download is counted (a short write); later ones only read
        writer = sqlite3.connect(path, isolation_level=None)
        writer.execute("BEGIN IMMEDIATE")
        page = me.request("GET", "/trial")  # a request that needed the lock would end in a 503 while it is held
        video = me.request("GET", clip)
        writer.execute("ROLLBACK")
        writer.close()
    services(app).engine.dispose()
    assert page.status_code == 200 and video.status_code == 200


@pytest.mark.parametrize(("kind", "sqlite_level", "postgres_level"), [("durable", 2, "on"), ("fast", 1, "off")])
def test_durable_sessions_flush_to_disk_and_fast_ones_do_not(
    app, kind: str, sqlite_level: int, postgres_level: str
) -> None:
    from sqlalchemy import text

    from survey_app.db import session_factory

    engine = services(app).engine
    with session_factory(engine, kind)() as session:  # type: ignore[arg-type]
        if engine.dialect.name == "sqlite":
            assert session.execute(text("PRAGMA synchronous")).scalar() == sqlite_level  # 2 = FULL, 1 = NORMAL
        else:
            assert session.execute(text("SHOW synchronous_commit")).scalar() == postgres_level


def test_sqlite_writers_queue_behind_each_other(tmp_path) -> None:
    import threading

    from sqlalchemy import text

    from survey_app.db import make_engine, session_factory
    from tests.survey.conftest import until_a_lock_is_awaited

    engine = make_engine(f"sqlite:///{tmp_path / 'queue.db'}")
    with engine.begin() as conn:
        conn.execute(text("CREATE TABLE t (x INTEGER)"))
    sessions = session_factory(engine)
    first = sessions()
    first.execute(text("INSERT INTO t VALUES (1)"))  # holds the writer lock
    order: list[str] = []

    def second() -> None:
        with sessions() as session:
            session.execute(text("INSERT INTO t VALUES (2)"))
            order.append("second wrote")
            session.commit()

    thread = threading.Thread(target=second)
    thread.start()
    until_a_lock_is_awaited(engine)  # the second writer is queued behind the first, not failed
    order.append("first commits")
    first.commit()
    first.close()
    thread.join(timeout=60)
    assert order == ["first commits", "second wrote"]  # it proceeded once the first writer committed
    with engine.connect() as conn:
        assert conn.execute(text("SELECT x FROM t ORDER BY x")).scalars().all() == [1, 2]
    engine.dispose()


def test_unknown_link_parameters_are_ignored_and_logged_and_the_ids_still_checked(app, visitor, caplog) -> None:
    me = visitor()
    with caplog.at_level("INFO"):
        page = me.request("GET", "/?PROLIFIC_PID=utm1&STUDY_ID=S&utm_source=mail&utm_source=again&ref=x")
    assert page.url.path == "/screen"
    logged = [r.getMessage() for r in caplog.records if r.name == "survey_app.app"]
    assert logged == ["entry link parameters ignored: ref, utm_source"]  # the names, never the values
    bad = visitor().enter(PROLIFIC_PID="bad id", STUDY_ID="S", utm_source="mail")
    assert bad.status_code == 400 and "PROLIFIC_PID must be" in bad.text
    twice = visitor().request("GET", "/?PROLIFIC_PID=a&PROLIFIC_PID=b&STUDY_ID=S")
    assert twice.status_code == 400 and "given 2 times" in twice.text


def test_pages_name_an_icon_so_no_browser_asks_for_favicon_ico(visitor) -> None:
    page = visitor().enter(PROLIFIC_PID="icon1", STUDY_ID="S")
    assert '<link rel="icon" href="data:,">' in page.text
