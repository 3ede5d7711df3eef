"""The survey's hardening, one test each: what used to give 500, lock out the admin, leak a session or
silently relabel answers is now refused, counted or served with a clear message (SQLite and PostgreSQL)."""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
import threading
from datetime import timedelta
from pathlib import Path

import httpx
import pandas as pd
import pytest
from click.testing import CliRunner
from flask import Flask
from sqlalchemy import create_engine, event, select, text, update

from spinestudy.cli import cli
from spinestudy.errors import SpineStudyError
from spinestudy.run import DEMO_SURVEY
from spinestudy.study import load_study
from survey_app import credentials, db, store, throttle
from survey_app.app import create_app
from survey_app.config import SurveyConfig
from survey_app.context import services
from survey_app.inputs import Answer
from survey_app.models import AdminSession, Assignment, Participant, Stimulus, TrialResponse, utcnow
from survey_app.simulate import SOURCE
from survey_app.stimulus_sync import ManifestChanged
from tests.survey.conftest import (
    REPO,
    STUDY_TOML,
    Visitor,
    database_digest,
    participant_page_data,
    until_a_lock_is_awaited,
)

PASSWORD = "hardening tests use this secret"


def rows(app: Flask, model: type, **where: object) -> list:
    with services(app).sessions() as session:
        return list(session.scalars(select(model).filter_by(**where)))


def refused(app: Flask, send, status: int, message: str) -> httpx.Response:
    before = database_digest(app)
    response = send()
    assert response.status_code == status, response.text[:300]
    assert message in response.text
    assert database_digest(app) == before, "a refused request changed the database"
    return response


def raw_json(me: Visitor, url: str, content: str) -> httpx.Response:
    return me.http.post(
        url, content=content.encode(), headers={"Content-Type": "application/json", "X-CSRFToken": me.csrf}
    )


def answer_body(trial: dict[str, str], **change: object) -> dict[str, object]:
    return {
        "clip_id": trial["clip-id"],
        "idempotency_key": trial["key"],
        "most_natural": "L",
        "least_natural": "R",
        "interact": "L",
        **change,
    }


def study_toml(**survey: object) -> str:
    """The test study with [survey] settings changed."""
    lines = STUDY_TOML.splitlines()
    for key, value in survey.items():
        line = f"{key} = {json.dumps(value)}"
        found = [i for i, old in enumerate(lines) if old.startswith(f"{key} = ")]
        if found:
            lines[found[0]] = line
        else:
            lines.insert(lines.index("[survey]") + 1, line)
    return "\n".join(lines)


@pytest.fixture
def own_app(stimuli: Path):
    """Make an app on its own SQLite file and its own copy of the stimuli, with [survey] settings changed."""
    made: list[Flask] = []

    def make(tmp_path: Path, survey: dict[str, object] | None = None, **config: object) -> tuple[Flask, Path]:
        copy = tmp_path / "stimuli"
        shutil.copytree(stimuli, copy)
        (copy / "study.toml").write_text(study_toml(**(survey or {})))
        settings = SurveyConfig(f"sqlite:///{tmp_path / 'own.db'}", copy, copy / "study.toml", **config)  # type: ignore[arg-type]
        made.append(create_app(settings))
        return made[-1], copy

    yield make
    for app in made:
        services(app).engine.dispose()


def client(app: Flask, remote_addr: str = "127.0.0.1", headers: dict[str, str] | None = None) -> Visitor:
    http = httpx.Client(
        transport=httpx.WSGITransport(app=app, remote_addr=remote_addr),
        base_url="http://testserver",
        headers=headers or {},
    )
    return Visitor(http, retry_for_s=0, app=app)


# --- input that used to give 500 --------------------------------------------------------------


def test_inputs_that_gave_500_get_a_4xx_and_change_nothing(app, visitor) -> None:
    me = visitor()
    trial = me.start("h-inputs")
    me.watch(trial["clip-id"])
    good = answer_body(trial)
    cases = [
        (json.dumps({**good, "reason": "nul \x00 here"}), "reason holds a control character"),
        (json.dumps({**good, "reason": "lone \ud800"}), "reason is not valid text"),
        (json.dumps({**good, "idempotency_key": trial["key"] + "\n"}), "idempotency_key must be"),
        (json.dumps({**good, "most_natural": "L\n"}), "most_natural must be one of"),
        ("[" * 5000 + "]" * 5000, "not valid JSON"),
    ]
    for content, message in cases:
        refused(app, lambda content=content: raw_json(me, "/api/answer", content), 400, message)
    for content in ('["play"]', '"ended"', "42", "null"):
        refused(app, lambda content=content: raw_json(me, "/api/event", content), 400, "must be a JSON object")
    for huge in ("1" + "0" * 400, "1e400", str(2**63 + 1)):
        body = f'{{"clip_id": "{trial["clip-id"]}", "kind": "play", "media_time_s": {huge}}}'
        refused(app, lambda body=body: raw_json(me, "/api/event", body), 400, "media_time_s")
    assert me.post_json("/api/answer", good).status_code == 200  # the real answer still goes in


def test_huge_screen_sizes_are_refused(app, visitor) -> None:
    me = visitor()
    me.enter(PROLIFIC_PID="h-screen", STUDY_ID="S")
    for width in (str(2**31 + 1), str(2**63 + 1), "1e9", "-5"):
        refused(app, lambda width=width: me.post_form("/screen", {"width": width, "height": "800"}), 400, "width")
    assert me.post_form("/screen", {"width": "1280", "height": "800"}).url.path == "/consent"


def test_a_trailing_newline_in_an_id_is_refused_not_a_second_participant(app, visitor) -> None:
    visitor().consent_and_check_screen(PROLIFIC_PID="h-newline", STUDY_ID="S")
    page = refused(app, lambda: visitor().enter(PROLIFIC_PID="h-newline\n", STUDY_ID="S"), 400, "PROLIFIC_PID must be")
    assert "Invalid study link" in page.text
    assert len(rows(app, Participant, participant_key="h-newline")) == 1


def test_a_missing_clip_file_is_a_clear_410(tmp_path, own_app) -> None:
    app, stimuli = own_app(tmp_path)
    me = client(app)
    trial = me.start("h-renamed")
    video = SOURCE.search(me.request("GET", "/trial").text).group(1)
    (stimuli / "clips" / f"{trial['clip-id']}.webm").rename(stimuli / "clips" / "renamed.webm")
    refused(app, lambda: me.request("GET", video), 410, "missing on the server")
    services(app).engine.dispose()


def test_a_relative_stimuli_folder_serves_its_clips(tmp_path, stimuli, monkeypatch) -> None:
    """`make run` passes data/stimuli relative to the cwd; Flask's send_file would resolve it against the package."""
    shutil.copytree(stimuli, tmp_path / "stimuli")
    (tmp_path / "stimuli" / "study.toml").write_text(study_toml())
    monkeypatch.chdir(tmp_path)
    app = create_app(SurveyConfig(f"sqlite:///{tmp_path / 'own.db'}", Path("stimuli"), Path("stimuli/study.toml")))
    try:
        me = client(app)
        trial = me.start("h-relative")
        video = SOURCE.search(me.request("GET", "/trial").text).group(1)
        served = me.request("GET", video)
        assert served.status_code == 200
        assert served.content == (stimuli / "clips" / f"{trial['clip-id']}.webm").read_bytes()
    finally:
        services(app).engine.dispose()


def answered_l_r_l(assignment: Assignment, participant_id: int, key: str) -> TrialResponse:
    """A stored answer (L most, R least, L to interact with) to the assignment, as another worker writes it."""
    return TrialResponse(
        assignment_id=assignment.id,
        participant_id=participant_id,
        stimulus_id=assignment.stimulus_id,
        idempotency_key=key,
        most_natural="L",
        least_natural="R",
        interact="L",
        watched_to_end=True,
    )


def test_a_concurrent_duplicate_answer_is_refused_not_a_500(app, visitor) -> None:
    """The second of two answers racing for one trial: PostgreSQL raises at the flush, SQLite waits for the lock."""
    me = visitor()
    trial = me.start("h-race")
    me.watch(trial["clip-id"])
    sessions = services(app).sessions
    with sessions() as first:
        person = first.scalars(select(Participant).filter_by(participant_key="h-race")).one()
        assignment = store.assignment_for_clip(first, person, trial["clip-id"])
        first.add(answered_l_r_l(assignment, person.id, "f" * 32))
        first.flush()  # holds the unique keys (PostgreSQL) or the write lock (SQLite) until the commit
        outcome: list[object] = []

        def second() -> None:
            with sessions() as other:
                racer = other.get(Participant, person.id)
                answer = Answer(
                    clip_id=trial["clip-id"],
                    idempotency_key="s" * 32,
                    most_natural="M",
                    least_natural="R",
                    interact="M",
                )
                try:
                    outcome.append(store.submit_answer(other, racer, answer, store.AnswerRules("warn", 2)))
                except Exception as err:
                    outcome.append(err)

        thread = threading.Thread(target=second)
        thread.start()
        until_a_lock_is_awaited(services(app).engine)
        first.commit()
    thread.join(10)
    (result,) = outcome
    assert isinstance(result, store.Rejected) and result.kind == "answered", result
    (stored,) = [
        r for r in rows(app, TrialResponse, participant_id=person.id) if r.stimulus_id == assignment.stimulus_id
    ]
    assert stored.idempotency_key == "f" * 32


def test_an_earlier_attempt_committed_while_a_retry_is_checked_acknowledges_the_retry(
    app, visitor, db_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A worker killed after sending COMMIT leaves PostgreSQL to finish the answer: when that commit lands
    between the retry's first look for its key and its checks, the retry gets the stored answer's
    acknowledgement, not "answered" or "not your current trial"."""
    if db_url.startswith("sqlite"):
        pytest.skip("SQLite serialises writers: no commit lands inside another answer's transaction")
    me = visitor()
    trial = me.start("h-orphan")
    me.watch(trial["clip-id"])
    sessions = services(app).sessions
    checked = store.current_shown

    def orphan_commits_first(session, participant, clip_id):
        with sessions() as orphan:
            assignment = store.assignment_for_clip(orphan, orphan.get(Participant, participant.id), clip_id)
            orphan.add(answered_l_r_l(assignment, participant.id, "o" * 32))
            orphan.commit()
        monkeypatch.setattr(store, "current_shown", checked)
        return checked(session, participant, clip_id)

    monkeypatch.setattr(store, "current_shown", orphan_commits_first)
    with sessions() as session:
        person = session.scalars(select(Participant).filter_by(participant_key="h-orphan")).one()
        answer = Answer(
            clip_id=trial["clip-id"], idempotency_key="o" * 32, most_natural="L", least_natural="R", interact="L"
        )
        ack = store.submit_answer(session, person, answer, store.AnswerRules("warn", 2))
    assert ack.replay and ack.clip_id == trial["clip-id"]
    stored = [r for r in rows(app, TrialResponse, participant_id=person.id) if r.idempotency_key == "o" * 32]
    assert len(stored) == 1


# --- playback events -------------------------------------------------------------------------


def test_events_are_limited_per_trial(app, visitor, stimuli) -> None:
    me = visitor()
    trial = me.start("h-flood")
    limit = load_study(stimuli / "study.toml").survey.max_events_per_trial
    for _ in range(limit):
        assert me.post_json("/api/event", {"clip_id": trial["clip-id"], "kind": "pause"}).status_code == 200
    refused(
        app,
        lambda: me.post_json("/api/event", {"clip_id": trial["clip-id"], "kind": "play"}),
        429,
        f"limit of {limit} playback events",
    )


def test_ended_is_refused_for_a_trial_not_yet_shown(app, visitor) -> None:
    me = visitor()
    me.consent_and_check_screen(PROLIFIC_PID="h-unshown", STUDY_ID="S")
    me.request("GET", "/start-practice")
    person = rows(app, Participant, participant_key="h-unshown")[0]
    later = next(a for a in rows(app, Assignment, participant_id=person.id) if a.trial_index == 0)
    clip_id = rows(app, Stimulus, id=later.stimulus_id)[0].clip_id
    refused(
        app, lambda: me.post_json("/api/event", {"clip_id": clip_id, "kind": "ended"}), 409, "not your current trial"
    )


def test_head_does_not_stamp_a_trial_as_started(app, visitor) -> None:
    me = visitor()
    me.consent_and_check_screen(PROLIFIC_PID="h-head", STUDY_ID="S")
    assert me.http.head("/start-practice").status_code == 302
    person = rows(app, Participant, participant_key="h-head")[0]
    assert all(a.started_at is None for a in rows(app, Assignment, participant_id=person.id))
    me.request("GET", "/start-practice")
    me.answer()
    assert me.http.head("/trial").status_code == 200
    first = next(a for a in rows(app, Assignment, participant_id=person.id) if a.trial_index == 0)
    assert first.started_at is None
    me.request("GET", "/trial")
    assert next(a for a in rows(app, Assignment, participant_id=person.id) if a.trial_index == 0).started_at is not None


# --- two tabs, lost sessions ------------------------------------------------------------------


def test_a_second_tab_is_told_its_different_answer_was_not_stored(app, visitor) -> None:
    me = visitor()
    me.start("h-tabs")
    tab_a = participant_page_data(me.request("GET", "/trial").text)
    tab_b = participant_page_data(me.request("GET", "/trial").text)  # the same trial, another page key
    assert tab_a["clip-id"] == tab_b["clip-id"] and tab_a["key"] != tab_b["key"]
    me.watch(tab_a["clip-id"])
    assert me.post_json("/api/answer", answer_body(tab_a)).status_code == 200
    response = refused(
        app,
        lambda: me.post_json("/api/answer", answer_body(tab_b, most_natural="M", interact="M")),
        409,
        "already answered, perhaps in another tab",
    )
    assert response.json()["kind"] == "answered" and response.json()["next"] == "/trial"
    person = rows(app, Participant, participant_key="h-tabs")[0]
    stored = [r for r in rows(app, TrialResponse, participant_id=person.id) if r.idempotency_key == tab_a["key"]]
    assert stored and stored[0].most_natural == "L"


def test_a_prolific_participant_is_recovered_by_pid_and_study_id(app, visitor) -> None:
    first = visitor()
    first.start("h-lost")
    where = participant_page_data(first.request("GET", "/trial").text)
    lost = visitor()  # cookies cleared
    assert lost.request("GET", "/trial").url.path != "/trial"
    again = lost.enter(PROLIFIC_PID="h-lost", STUDY_ID="S", SESSION_ID="new-session")
    assert again.url.path == "/trial" and participant_page_data(again.text)["clip-id"] == where["clip-id"]
    other_study = visitor().enter(PROLIFIC_PID="h-lost", STUDY_ID="OTHER")
    assert other_study.status_code == 403 and "another study link" in other_study.text
    assert len(rows(app, Participant, participant_key="h-lost")) == 1


def test_without_a_link_and_anonymous_off_the_page_asks_for_the_link(tmp_path, own_app) -> None:
    from dataclasses import replace

    strict, _ = own_app(tmp_path, {"allow_anonymous": False, "entry_limit_per_address": 1})
    page = client(strict).enter()
    assert page.status_code == 403 and "open the study from your recruiting platform" in page.text
    assert rows(strict, Participant) == []
    demo = create_app(replace(services(strict).config, survey_overrides=DEMO_SURVEY))
    for _ in range(2):  # the demo's visitors, all from one address, pass the per-address limit of 1
        me = client(demo)
        assert me.enter().url.path == "/screen"
        me.screen()
        assert me.post_form("/consent", {"consent": "accept"}).url.path == "/instructions"
    for made in (strict, demo):
        services(made).engine.dispose()


def test_an_override_of_no_survey_setting_is_refused(tmp_path, own_app) -> None:
    from dataclasses import replace

    made, _ = own_app(tmp_path, {})
    config = replace(services(made).config, survey_overrides={"allow_anonymus": True})
    with pytest.raises(SpineStudyError, match=r"^no such \[survey\] setting to override: allow_anonymus$"):
        create_app(config)


def test_the_shipped_study_refuses_anonymous_visitors() -> None:
    assert load_study(REPO / "data" / "study.toml").survey.allow_anonymous is False


# --- admin sessions and passwords -------------------------------------------------------------


@pytest.fixture(scope="module")
def admin_app(app: Flask) -> Flask:
    with services(app).sessions() as session:
        credentials.set_admin_password(session, PASSWORD)
    return app


def logged_in(app: Flask, addr: str) -> Visitor:
    me = client(app, addr)
    me.request("GET", "/admin/login")
    assert me.post_form("/admin/login", {"password": PASSWORD}).url.path == "/admin"
    return me


def copied(app: Flask, me: Visitor) -> Visitor:
    thief = client(app, "10.66.0.1")
    thief.http.cookies.set("session", me.http.cookies["session"], domain="testserver.local")
    return thief


def test_logout_revokes_a_copied_session_cookie(admin_app) -> None:
    me = logged_in(admin_app, "10.20.0.1")
    thief = copied(admin_app, me)
    assert thief.request("GET", "/admin/export.csv").status_code == 200
    me.post_form("/admin/logout", {})
    assert thief.request("GET", "/admin/export.csv").url.path == "/admin/login"
    assert me.request("GET", "/admin").url.path == "/admin/login"


def test_a_new_password_and_a_rotated_key_end_admin_sessions(admin_app) -> None:
    me = logged_in(admin_app, "10.20.0.2")
    with services(admin_app).sessions() as session:
        credentials.set_admin_password(session, PASSWORD)
    assert me.request("GET", "/admin").url.path == "/admin/login"
    me = logged_in(admin_app, "10.20.0.3")
    with services(admin_app).sessions() as session:
        key = store.get_setting(session, "secret_key")
        credentials.rotate_secret_key(session)
        assert store.get_setting(session, "secret_key") != key
        store.put_setting(session, "secret_key", key)  # the other tests' app keeps its key
        session.commit()
    assert me.request("GET", "/admin").url.path == "/admin/login"


def test_admin_sessions_expire(admin_app) -> None:
    me = logged_in(admin_app, "10.20.0.4")
    with services(admin_app).sessions() as session:
        session.execute(update(AdminSession).values(expires_at=utcnow() - timedelta(seconds=1)))
        session.commit()
    assert me.request("GET", "/admin").url.path == "/admin/login"


def test_a_rotated_key_drops_participant_cookies_and_the_link_recovers_them(tmp_path, own_app) -> None:
    app, _ = own_app(tmp_path, {"allow_anonymous": False})
    me = client(app)
    me.start("h-rotate")
    where = participant_page_data(me.request("GET", "/trial").text)
    with services(app).sessions() as session:
        credentials.rotate_secret_key(session)
    restarted = create_app(services(app).config)
    browser = client(restarted)  # the same browser with its old cookie, on the restarted server
    browser.http.cookies = me.http.cookies
    lost = browser.request("GET", "/trial")
    assert lost.url.path == "/" and "continue where you left off" in lost.text
    again = browser.enter(PROLIFIC_PID="h-rotate", STUDY_ID="S")
    assert participant_page_data(again.text)["clip-id"] == where["clip-id"]
    for made in (app, restarted):
        services(made).engine.dispose()


# --- the login throttle -----------------------------------------------------------------------


def test_backoff_doubles_after_the_free_failures_and_is_forgotten() -> None:
    policy = throttle.Backoff(free=5, base_s=2.0, cap_s=900.0, forget_after=timedelta(hours=1))
    assert [policy.lock_for(n).total_seconds() for n in (5, 6, 7, 8, 20)] == [2, 4, 8, 16, 900]


def test_reserved_attempts_lock_and_unlock_on_the_database_clock(admin_app) -> None:
    policy = throttle.Backoff(free=3, base_s=10.0, cap_s=900.0, forget_after=timedelta(hours=1))
    scopes = {"login-address:test-clock": policy}
    start = utcnow()
    with services(admin_app).sessions() as session:
        outcomes = []
        for offset_s in (0, 1, 2, 3, 13, 14, 34):
            locked, _attempt = throttle.reserve_login(session, scopes, "test", start + timedelta(seconds=offset_s))
            session.commit()
            outcomes.append(locked is None)
        # 3 free (the third locks 10 s); at 3 s still locked; at 13 s one more (locks 20 s); 14 s locked; 34 s open
        assert outcomes == [True, True, True, False, True, False, True]
        throttle.unlock_logins(session)
        session.commit()


@pytest.fixture(scope="module")
def login_server(survey_config: SurveyConfig, admin_app: Flask):
    from dataclasses import replace

    from werkzeug.security import generate_password_hash

    from tests.survey.conftest import Server

    with services(admin_app).sessions() as session:  # a cheap hash: counting is tested, not scrypt
        store.put_setting(session, "admin_password_hash", generate_password_hash(PASSWORD, "pbkdf2:sha256:1000"))
        session.commit()
    running = Server(replace(survey_config, proxies=1), workers=2, threads=4)
    running.start()
    yield running
    running.stop()


def guess(
    url: str, addr: str, password: str, barrier: threading.Barrier | None = None, http: httpx.Client | None = None
) -> httpx.Response:
    own = http is None
    http = http or httpx.Client(base_url=url, timeout=30, headers={"X-Forwarded-For": addr})
    try:
        page = http.get("/admin/login", headers={"Connection": "close"})  # no idle keep-alive for gunicorn to drop
        token = page.text.split('name="csrf-token" content="')[1].split('"')[0]
        if barrier is not None:
            barrier.wait()
        return http.post("/admin/login", data={"password": password, "csrf_token": token})
    finally:
        if own:
            http.close()


@pytest.mark.slow
def test_login_lockout_is_atomic_per_address_and_global_and_spares_the_real_admin(login_server, survey_config) -> None:
    url = login_server.url
    # the admin's browser is idle while 60 guesses run: it keeps no connection open for gunicorn to drop meanwhile
    no_idle = httpx.Limits(max_keepalive_connections=0)
    admin = httpx.Client(base_url=url, timeout=30, headers={"X-Forwarded-For": "10.1.0.1"}, limits=no_idle)
    assert guess(url, "10.1.0.1", PASSWORD, http=admin).status_code == 302  # earns this browser a device cookie
    admin.post("/admin/logout", data={"csrf_token": admin.get("/admin").text.split('content="')[1].split('"')[0]})

    barrier = threading.Barrier(60)
    results: list[int] = []
    threads = [
        threading.Thread(target=lambda: results.append(guess(url, "10.1.0.1", "wrong guess", barrier).status_code))
        for _ in range(60)
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sorted(set(results)) == [401, 429] and results.count(401) == 5  # exactly 5 of 60 concurrent guesses checked
    locked = guess(url, "10.1.0.1", PASSWORD)
    assert locked.status_code == 429 and "Retry-After" in locked.headers  # a stranger at that address waits
    assert guess(url, "10.1.0.1", PASSWORD, http=admin).status_code == 302  # the admin's browser does not

    checked = 5
    for i in range(2, 12):  # 10 more addresses x 5 guesses: the global cap of 50 closes
        checked += sum(guess(url, f"10.1.0.{i}", "wrong guess").status_code == 401 for _ in range(5))
    assert checked == 50
    assert guess(url, "10.1.0.200", PASSWORD).status_code == 429  # a new address: globally locked
    assert guess(url, "10.1.0.200", PASSWORD, http=admin).status_code == 302  # the admin's browser still gets in
    unlocked = CliRunner().invoke(cli, ["survey", "unlock-admin", "--db", survey_config.database_url])
    assert unlocked.exit_code == 0 and "unlocked" in unlocked.output
    assert guess(url, "10.1.0.200", PASSWORD).status_code == 302
    admin.close()


# --- entry rate limit -------------------------------------------------------------------------


def test_entry_is_limited_per_address_behind_a_proxy(tmp_path, own_app) -> None:
    app, _ = own_app(tmp_path, {"entry_limit_per_address": 3}, proxies=1)
    for i in range(3):
        assert (
            client(app, headers={"X-Forwarded-For": "203.0.113.7"})
            .enter(PROLIFIC_PID=f"h-rate{i}", STUDY_ID="S")
            .url.path
            == "/screen"
        )
        bot = client(app, headers={"X-Forwarded-For": "203.0.113.7"})
    bot.enter(PROLIFIC_PID="h-rate-bot", STUDY_ID="S")
    bot.screen()
    for i in range(3):
        me = client(app, headers={"X-Forwarded-For": "203.0.113.7"})
        me.enter(PROLIFIC_PID=f"h-rate{i}", STUDY_ID="S")
        me.screen()
        assert me.post_form("/consent", {"consent": "accept"}).url.path == "/instructions"
    refused(app, lambda: bot.post_form("/consent", {"consent": "accept"}), 429, "Too many people have started")
    other = client(app, headers={"X-Forwarded-For": "198.51.100.9"})
    other.enter(PROLIFIC_PID="h-rate-other", STUDY_ID="S")
    other.screen()
    assert other.post_form("/consent", {"consent": "accept"}).url.path == "/instructions"
    services(app).engine.dispose()


def test_without_proxies_a_forged_forwarded_for_does_not_dodge_the_limit(tmp_path, own_app) -> None:
    app, _ = own_app(tmp_path, {"entry_limit_per_address": 1})
    first = client(app, headers={"X-Forwarded-For": "1.1.1.1"})
    first.enter(PROLIFIC_PID="h-forged1", STUDY_ID="S")
    first.screen()
    assert first.post_form("/consent", {"consent": "accept"}).url.path == "/instructions"
    second = client(app, headers={"X-Forwarded-For": "2.2.2.2"})
    second.enter(PROLIFIC_PID="h-forged2", STUDY_ID="S")
    second.screen()
    refused(app, lambda: second.post_form("/consent", {"consent": "accept"}), 429, "Too many people")
    services(app).engine.dispose()


# --- security headers and CSV export ----------------------------------------------------------


def test_security_headers_on_pages_api_and_media(visitor) -> None:
    me = visitor()
    trial = me.start("h-headers")
    for response in (
        me.request("GET", "/trial"),
        me.post_json("/api/event", {"clip_id": trial["clip-id"], "kind": "pause"}),
        me.request("GET", SOURCE.search(me.request("GET", "/trial").text).group(1)),
    ):
        headers = response.headers
        assert "frame-ancestors 'none'" in headers["content-security-policy"]
        assert "script-src 'self'" in headers["content-security-policy"]
        assert headers["x-frame-options"] == "DENY" and headers["x-content-type-options"] == "nosniff"
        assert headers["referrer-policy"] == "same-origin"
    assert me.request("GET", "/trial").headers["cache-control"] == "no-store"


def test_csv_exports_cannot_run_formulas(admin_app, visitor, tmp_path, survey_config) -> None:
    me = visitor()
    me.start("h-formula")
    reasons = ['=HYPERLINK("http://evil","x")', "+cmd|' /C calc'!A0", "@SUM(1+1)", "-2+3"]
    for reason in reasons[:3]:
        assert me.answer(reason=reason).status_code == 200
    admin = logged_in(admin_app, "10.30.0.1")
    exported = pd.read_csv(
        pd.io.common.BytesIO(admin.request("GET", "/admin/export.csv").content), keep_default_na=False
    )
    mine = exported[exported.participant_id == "h-formula"]
    assert sorted(mine.reason) == sorted(f"'{r}" for r in reasons[:3])
    out = tmp_path / "r.csv"
    result = CliRunner().invoke(
        cli,
        [
            "survey",
            "export",
            "--db",
            survey_config.database_url,
            "--study",
            str(survey_config.study_file),
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    assert all(not str(v).startswith(("=", "+", "@", "-")) for v in pd.read_csv(out, keep_default_na=False).reason)
    parquet = pd.read_parquet(pd.io.common.BytesIO(admin.request("GET", "/admin/export.parquet").content))
    assert sorted(parquet[parquet.participant_id == "h-formula"].reason) == sorted(reasons[:3])  # the data as typed


# --- manifest versioning ----------------------------------------------------------------------


def test_a_changed_manifest_is_refused_with_what_to_do(tmp_path, own_app) -> None:
    app, stimuli = own_app(tmp_path)
    config = services(app).config
    services(app).engine.dispose()
    manifest = json.loads((stimuli / "manifest.json").read_text())
    original = json.dumps(manifest)
    manifest["clips"][0]["panels"] = list(reversed(manifest["clips"][0]["panels"]))
    (stimuli / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ManifestChanged, match="panels") as err:
        create_app(config)
    assert "use a new database" in str(err.value) and "spinestudy survey migrate-manifest" in str(err.value)
    assert "\n" not in str(err.value)
    refused_migration = CliRunner().invoke(
        cli, ["survey", "migrate-manifest", "--db", config.database_url, "--stimuli", str(stimuli)]
    )
    assert refused_migration.exit_code == 1 and "need a new database" in refused_migration.output

    manifest = json.loads(original)  # only a re-encoded file: a new hash under a new name
    clip = manifest["clips"][0]
    shutil.copy(stimuli / clip["file"], stimuli / "clips" / "reencoded.webm")
    clip["file"], clip["sha256"] = "clips/reencoded.webm", "1" * 64
    (stimuli / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(SpineStudyError, match="sha256"):
        create_app(config)
    migrated = CliRunner().invoke(
        cli, ["survey", "migrate-manifest", "--db", config.database_url, "--stimuli", str(stimuli)]
    )
    assert migrated.exit_code == 0 and "2 change(s) adopted" in migrated.output, migrated.output
    again = create_app(config)
    assert rows(again, Stimulus, clip_id=clip["clip_id"])[0].file == "clips/reencoded.webm"
    services(again).engine.dispose()


# --- outages ----------------------------------------------------------------------------------


@pytest.fixture
def short_waits(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(db, "BUSY_TIMEOUT_S", 1.0)


def test_sqlite_locked_by_another_process_is_a_503_that_retries(tmp_path, short_waits, own_app) -> None:
    app, _ = own_app(tmp_path)
    me = client(app)
    trial = me.start("h-locked")
    holder = sqlite3.connect(tmp_path / "own.db", isolation_level=None)
    holder.execute("BEGIN IMMEDIATE")
    try:
        busy = me.http.post(  # while the other process still holds the lock: the request gave up, not waited
            "/api/event", json={"clip_id": trial["clip-id"], "kind": "play"}, headers={"X-CSRFToken": me.csrf}
        )
        assert busy.status_code == 503 and busy.json()["kind"] == "unavailable" and busy.headers["retry-after"] == "5"
        assert me.http.get("/trial").status_code == 200  # reading pages goes on
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    assert me.post_json("/api/event", {"clip_id": trial["clip-id"], "kind": "play"}).status_code == 200
    services(app).engine.dispose()


def test_a_full_disk_is_a_friendly_503_page(tmp_path, short_waits, own_app) -> None:
    mount = tmp_path / "small"
    mount.mkdir()
    import subprocess

    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mount)], capture_output=True).returncode:
        pytest.skip("mounting a small tmpfs needs root")
    try:
        app, _ = own_app(mount)
        me = client(app)
        me.start("h-full")
        filler = mount / "filler"
        descriptor = os.open(filler, os.O_WRONLY | os.O_CREAT)
        try:
            while os.write(descriptor, b"\0" * 4096):
                pass
        except OSError:
            pass  # the disk is full
        finally:
            os.close(descriptor)
        clip_id = participant_page_data(me.http.get("/trial").text)["clip-id"]
        statuses = []
        for _ in range(25):  # SQLite reuses the WAL space it has; the first write needing more hits the full disk
            response = me.http.post(
                "/api/event", json={"clip_id": clip_id, "kind": "pause"}, headers={"X-CSRFToken": me.csrf}
            )
            statuses.append(response.status_code)
            if response.status_code == 503:
                break
        assert statuses[-1] == 503 and 500 not in statuses, statuses
        assert "busy" in response.json()["error"]
        newcomer = client(app)
        newcomer.enter(PROLIFIC_PID="h-full-2", STUDY_ID="S")
        newcomer.screen()  # kept in the session: nothing written yet
        page = newcomer.http.post("/consent", data={"consent": "accept", "csrf_token": newcomer.csrf})
        assert page.status_code == 503 and "Please wait" in page.text and 'http-equiv="refresh"' in page.text
        filler.unlink()
        assert me.http.get("/trial").status_code == 200
        services(app).engine.dispose()
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def test_postgres_lock_waits_end_in_a_503(app, visitor, short_waits) -> None:
    engine = services(app).engine
    if engine.dialect.name != "postgresql":
        pytest.skip("SQLite's locking is covered above")
    me = visitor()
    trial = me.start("h-pglock")
    holder = create_engine(engine.url)
    with holder.connect() as conn:
        conn.execute(text("LOCK TABLE event IN ACCESS EXCLUSIVE MODE"))
        busy = me.http.post(  # while the table is still locked: the request gave up, not waited
            "/api/event", json={"clip_id": trial["clip-id"], "kind": "play"}, headers={"X-CSRFToken": me.csrf}
        )
        assert busy.status_code == 503 and "busy" in busy.json()["error"]
        conn.rollback()
    holder.dispose()
    assert me.post_json("/api/event", {"clip_id": trial["clip-id"], "kind": "play"}).status_code == 200


def test_outage_errors_are_told_from_bugs() -> None:
    import psycopg
    from sqlalchemy.exc import IntegrityError, OperationalError

    assert db.is_outage(OperationalError("INSERT", {}, psycopg.errors.DiskFull("no space left on device")))
    assert db.is_outage(OperationalError("INSERT", {}, psycopg.errors.LockNotAvailable("lock timeout")))
    assert db.is_outage(OperationalError("INSERT", {}, sqlite3.OperationalError("database is locked")))
    assert not db.is_outage(IntegrityError("INSERT", {}, psycopg.errors.UniqueViolation("duplicate")))
    assert not db.is_outage(ValueError("a bug"))


# --- one database session per request ---------------------------------------------------------


def test_each_request_holds_one_connection_at_a_time(tmp_path, own_app) -> None:
    app, _ = own_app(tmp_path)
    engine = services(app).engine
    out = {"now": 0, "most": 0}

    def checkout(*_args: object) -> None:
        out["now"] += 1
        out["most"] = max(out["most"], out["now"])

    def checkin(*_args: object) -> None:
        out["now"] -= 1

    event.listen(engine, "checkout", checkout)
    event.listen(engine, "checkin", checkin)
    me = client(app)
    me.start("h-one-session")  # consent, screen, practice with its stamping page loads, an answer
    me.answer()
    assert out["most"] == 1 and out["now"] == 0
    engine.dispose()


def test_every_view_declares_its_inputs(app) -> None:
    """The one validation layer: create_app refuses a view without `accepts`; here is the list it checked."""
    declared = {name: view.accepts for name, view in app.view_functions.items() if name != "static"}
    assert {
        "participant.entry",
        "participant.consent",
        "api.answer",
        "api.event",
        "admin.login",
        "admin.export",
    } <= set(declared)
