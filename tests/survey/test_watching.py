"""Watching over HTTP: the server decides that a clip was watched; endings, attention checks, review and pay."""

from __future__ import annotations

import io
import json
import shutil
from datetime import timedelta
from pathlib import Path

import httpx
import pandas as pd
import pytest
from flask import Flask
from sqlalchemy import select, update

from survey_app import credentials
from survey_app.app import create_app
from survey_app.config import SurveyConfig
from survey_app.context import DatabaseClock, services
from survey_app.models import Assignment, Event, Participant, utcnow
from survey_app.participant_review import CODEBOOK
from survey_app.simulate import SOURCE
from tests.survey.conftest import STUDY_TOML, Visitor, participant_page_data
from tests.survey.pages import checked_answer

PASSWORD = "review and pay with this secret"
STRICT = {"min_watch_fraction": 0.9}  # a 2 s clip must take 1.8 s from play to ended


ATTENTION_OFF = STUDY_TOML[STUDY_TOML.index("[survey.attention]") : STUDY_TOML.index("[exclusion]")]


def study_toml(survey: dict[str, object], tables: str = "", attention: str | None = None) -> str:
    """The test study with [survey] settings changed, more tables, and another [survey.attention]."""
    text = STUDY_TOML.replace(ATTENTION_OFF, attention or ATTENTION_OFF)
    for header in (line for line in tables.splitlines() if line.startswith("[survey.endings.")):
        start = text.find(header)
        if start >= 0:  # the conftest's own entry for this ending gives way
            text = text[:start] + text[text.index("\n\n", start) + 2 :]
    lines = text.splitlines()
    for key, value in survey.items():
        found = [i for i, old in enumerate(lines) if old.startswith(f"{key} = ")]
        line = f"{key} = {json.dumps(value)}"
        if found:
            lines[found[0]] = line
        else:
            lines.insert(lines.index("[survey]") + 1, line)
    return "\n".join(lines).replace("[exclusion]", f"{tables}\n[exclusion]")


@pytest.fixture
def make_app(stimuli: Path, tmp_path: Path):
    made: list[Flask] = []

    def make(
        survey: dict[str, object] | None = None, tables: str = "", attention: str | None = None, **config: object
    ) -> Flask:
        copy = tmp_path / f"stimuli{len(made)}"
        shutil.copytree(stimuli, copy)
        (copy / "study.toml").write_text(study_toml(survey or {}, tables, attention))
        made.append(create_app(SurveyConfig(f"sqlite:///{copy}.db", copy, copy / "study.toml", **config)))  # type: ignore[arg-type]
        return made[-1]

    yield make
    for app in made:
        services(app).engine.dispose()


def client(app: Flask) -> Visitor:
    return Visitor(
        httpx.Client(transport=httpx.WSGITransport(app=app), base_url="http://testserver"), retry_for_s=0, app=app
    )


def clock(app: Flask) -> DatabaseClock:
    """The app's reading of the database's clock: advanced instead of sleeping."""
    return services(app).clock


def rows(app: Flask, model: type, **where: object) -> list:
    with services(app).sessions() as session:
        return list(session.scalars(select(model).filter_by(**where)))


def event(me: Visitor, clip_id: str, kind: str) -> httpx.Response:
    return me.post_json("/api/event", {"clip_id": clip_id, "kind": kind, "media_time_s": 0.0})


def answer_body(page: dict[str, str], most: str = "L", least: str = "R", interact: str = "L") -> dict[str, object]:
    return {
        "clip_id": page["clip-id"],
        "idempotency_key": page["key"],
        "most_natural": most,
        "least_natural": least,
        "interact": interact,
    }


def start(me: Visitor, pid: str) -> dict[str, str]:
    me.consent_and_check_screen(PROLIFIC_PID=pid, STUDY_ID="S", SESSION_ID="X")
    me.request("GET", "/start-practice")
    return participant_page_data(me.request("GET", "/trial").text)


# --- the server verifies watching -------------------------------------------------------------


def test_a_client_that_never_fetches_the_clips_cannot_get_the_completion_code(make_app) -> None:
    app = make_app(STRICT)
    bot = client(app)
    page = start(bot, "bot1")
    assert event(bot, page["clip-id"], "play").status_code == 200
    clock(app).advance(2.1)  # longer than the clip: only the missing download gives it away
    refused = event(bot, page["clip-id"], "ended")
    assert (
        refused.status_code == 409
        and refused.json()["kind"] == "unwatched"
        and "did not load" in refused.json()["error"]
    )
    blocked = bot.post_json("/api/answer", answer_body(page))
    assert blocked.status_code == 409 and "watched to its end" in blocked.json()["error"]
    assert bot.request("GET", "/complete").url.path == "/trial"
    assert "TEST-DONE-42" not in bot.request("GET", "/").text
    person = rows(app, Participant, participant_key="bot1")[0]
    kinds = [
        e.kind for a in rows(app, Assignment, participant_id=person.id) for e in rows(app, Event, assignment_id=a.id)
    ]
    assert "ended-refused" in kinds and person.completed_at is None


def test_ended_counts_only_after_the_clip_could_have_played_at_normal_speed(make_app) -> None:
    app = make_app(STRICT)
    me = client(app)
    page = start(me, "fast1")
    html = me.request("GET", "/trial").text
    me.request("GET", SOURCE.search(html).group(1))  # the whole clip
    with services(app).sessions() as session:
        clock(app).stop(session)  # from here on the clock moves only when the test says
    assert event(me, page["clip-id"], "play").status_code == 200
    clock(app).advance(0.2)  # a 16x playback rate: the 2 s clip "ends" after 0.13 s
    early = event(me, page["clip-id"], "ended")
    assert early.status_code == 409 and "normal speed" in early.json()["error"]
    assert early.json()["wait_s"] == pytest.approx(1.6, abs=0.001)  # 0.9 x 2 s needed, 0.2 s watched
    assert me.post_json("/api/answer", answer_body(page)).status_code == 409
    clock(app).advance(1.5)
    assert event(me, page["clip-id"], "ended").json()["wait_s"] == pytest.approx(0.1, abs=0.001)
    clock(app).advance(0.1)
    assert event(me, page["clip-id"], "ended").status_code == 200
    assert me.post_json("/api/answer", answer_body(page)).status_code == 200


def test_an_ended_a_fraction_of_a_millisecond_early_is_told_to_wait_not_given_up(make_app) -> None:
    """A refusal for timing always names a wait above zero: a wait rounded to 0 made a simulated participant give
    up on the clip (the durability test's rare 409 on the answer), and told a page there was nothing to wait for."""
    from survey_app import store
    from survey_app.inputs import Rejected

    app = make_app(STRICT)
    me = client(app)
    page = start(me, "early1")
    me.request("GET", SOURCE.search(me.request("GET", "/trial").text).group(1))
    assert event(me, page["clip-id"], "play").status_code == 200
    with services(app).sessions() as session:
        person = session.scalars(select(Participant).filter_by(participant_key="early1")).one()
        played = (
            session.scalars(
                select(Assignment)
                .filter_by(participant_id=person.id, first_ended_at=None)
                .where(Assignment.play_started_at.is_not(None))
            )
            .one()
            .play_started_at
        )
        rules = store.WatchRules(30, 0.9)
        with pytest.raises(Rejected) as refused:  # 1.8 s are needed; 0.2 ms are missing
            store.record_event(
                session, person, page["clip-id"], "ended", None, rules, at=played + timedelta(seconds=1.7998)
            )
        assert refused.value.kind == "unwatched" and refused.value.extra["wait_s"] == 0.001
        session.rollback()
        store.record_event(session, person, page["clip-id"], "ended", None, rules, at=played + timedelta(seconds=1.8))
        session.commit()
    assert me.post_json("/api/answer", answer_body(page)).status_code == 200


def test_part_of_the_clip_is_not_enough(make_app) -> None:
    app = make_app(STRICT)
    me = client(app)
    page = start(me, "partial1")
    me.request("GET", SOURCE.search(me.request("GET", "/trial").text).group(1), headers={"Range": "bytes=0-99"})
    event(me, page["clip-id"], "play")
    clock(app).advance(1.9)
    assert event(me, page["clip-id"], "ended").status_code == 409


@pytest.mark.parametrize(("sender", "header"), [("x-accel-redirect", "X-Accel-Redirect"), ("x-sendfile", "X-Sendfile")])
def test_production_media_is_authorised_by_the_app_and_sent_by_the_proxy(make_app, sender: str, header: str) -> None:
    app = make_app(STRICT, media_sender=sender)
    me = client(app)
    page = start(me, f"proxy-{sender}")
    url = SOURCE.search(me.request("GET", "/trial").text).group(1)
    handed = me.request("GET", url)
    assert handed.status_code == 200 and handed.headers["content-type"] == "video/webm"
    if sender == "x-accel-redirect":
        assert handed.headers[header] == f"/protected-stimuli/clips/{page['clip-id']}.webm" and handed.content == b""
    else:
        assert handed.headers[header].endswith(f"/clips/{page['clip-id']}.webm")
    event(me, page["clip-id"], "play")
    clock(app).advance(1.85)
    assert event(me, page["clip-id"], "ended").status_code == 200  # the bytes handed over were counted
    other = client(app)
    start(other, f"proxy-other-{sender}")
    assert other.request("GET", url).status_code == 404  # authorised for its own participant only


# --- failed playback, endings ----------------------------------------------------------------


def test_a_clip_that_fails_leads_to_the_technical_problem_code_and_leaves_balancing(make_app) -> None:
    app = make_app(
        {}, '[survey.endings.technical_problem]\ncode = "TECH-9"\nurl = "https://app.prolific.test/c?cc={code}"\n'
    )
    me = client(app)
    page = start(me, "broken1")
    unfounded = me.post_json("/api/problem", {"clip_id": page["clip-id"], "reason": "error"})
    assert unfounded.status_code == 409 and unfounded.json()["retry"]  # no playback problem was reported
    for _ in range(3):  # max_playback_failures = 3
        assert event(me, page["clip-id"], "error").status_code == 200
    no_bytes = me.post_json("/api/problem", {"clip_id": page["clip-id"], "reason": "error"})
    assert no_bytes.status_code == 409 and no_bytes.json()["kind"] == "unearned" and no_bytes.json()["retry"]
    assert "did not reach your browser" in no_bytes.json()["error"]
    url = SOURCE.search(me.request("GET", "/trial").text).group(1)
    assert me.request("GET", url, headers={"Range": "bytes=0-99"}).status_code == 206  # some of the clip arrived
    reported = me.post_json("/api/problem", {"clip_id": page["clip-id"], "reason": "error"})
    assert reported.status_code == 200 and reported.json()["next"] == "/technical-problem"
    ending = me.request("GET", "/trial")
    assert ending.url.path == "/technical-problem" and "TECH-9" in ending.text
    assert 'content="3;url=https://app.prolific.test/c?cc=TECH-9"' in ending.text
    person = rows(app, Participant, participant_key="broken1")[0]
    assert person.ended_reason == "technical-problem:error"
    # the next participant gets the variant the broken one had held
    after = client(app)
    start(after, "after-broken")
    assert rows(app, Participant, participant_key="after-broken")[0].variant == person.variant


def test_every_ending_has_its_code_and_redirect(make_app) -> None:
    tables = "".join(
        f'[survey.endings.{name}]\ncode = "{code}"\nurl = "https://app.prolific.test/{name}?cc={{code}}"\n'
        for name, code in (("completed", "DONE-1"), ("no_consent", "NOPE-2"), ("screened_out", "SMALL-3"))
    )
    app = make_app({}, tables)
    decliner = client(app)
    decliner.enter(PROLIFIC_PID="decline2", STUDY_ID="S")
    decliner.screen()
    page = decliner.post_form("/consent", {"consent": "decline"})
    assert "NOPE-2" in page.text and "url=https://app.prolific.test/no_consent?cc=NOPE-2" in page.text
    small = client(app)
    small.enter(PROLIFIC_PID="small2", STUDY_ID="S")
    small.screen(600, 400)
    page = small.post_form("/screen/leave", {})
    assert "SMALL-3" in page.text and "url=https://app.prolific.test/screened_out?cc=SMALL-3" in page.text
    done = client(app)
    start(done, "done2")
    while done.request("GET", "/trial").url.path == "/trial":
        assert done.answer().status_code == 200
    page = done.request("GET", "/")
    assert "DONE-1" in page.text and "url=https://app.prolific.test/completed?cc=DONE-1" in page.text


def test_tablets_can_be_allowed(make_app) -> None:
    app = make_app({"allow_tablet": True})
    me = Visitor(
        httpx.Client(
            transport=httpx.WSGITransport(app=app),
            base_url="http://testserver",
            headers={
                "User-Agent": "Mozilla/5.0 (iPad; CPU OS 17_0 like Mac OS X) AppleWebKit/605.1.15 (KHTML, like Gecko) "
                "Version/17.0 Mobile/15E148 Safari/604.1"
            },
        ),
        retry_for_s=0,
    )
    assert me.consent_and_check_screen(PROLIFIC_PID="ipad2", STUDY_ID="S").url.path == "/instructions"


# --- attention checks ------------------------------------------------------------------------

CHECKS = '[survey.attention]\ncount = 2\npositions = [1, 3]\nkind = "instructed"\nfail_limit = 2\n\n'


def run_through(me: Visitor, fail: int) -> list[str]:
    """Answer the whole study, failing the first `fail` attention checks; returns the instructions seen."""
    seen = []
    while (page := me.request("GET", "/trial")).url.path == "/trial":
        data = participant_page_data(page.text)
        if "check" in data:
            seen.append(data["check"])
            me.watch(data["clip-id"])
            expected = "".join(checked_answer(page.text, None)[:3])  # type: ignore[index]
            if len(seen) <= fail:
                expected = expected[1] + expected[0] + expected[2]  # most and least swapped
            response = me.post_json("/api/answer", answer_body(data, *expected))
        else:  # varied answers, or the position-lining rule would exclude the participant
            most, least = [("L", "R"), ("M", "L"), ("R", "M")][int(data["trial-index"]) % 3]
            response = me.answer(most=most, least=least, interact=most)
        assert response.status_code == 200, response.text
    return seen


def test_attention_checks_take_their_places_and_are_scored(make_app) -> None:
    app = make_app(attention=CHECKS)
    good = client(app)
    start(good, "attentive")
    assert run_through(good, fail=0) == ["instructed", "instructed"]
    person = rows(app, Participant, participant_key="attentive")[0]
    assignments = sorted(rows(app, Assignment, participant_id=person.id), key=lambda a: a.trial_index)
    assert [a.trial_index for a in assignments if a.expected_answer] == [1, 3]  # positions = [1, 3]
    assert person.completed_at is not None and person.ended_reason is None

    once = client(app)
    start(once, "failed-once")
    run_through(once, fail=1)
    assert rows(app, Participant, participant_key="failed-once")[0].completed_at is not None  # one failure: goes on

    twice = client(app)
    start(twice, "failed-twice")
    run_through(twice, fail=2)
    ended = rows(app, Participant, participant_key="failed-twice")[0]
    assert ended.ended_reason == "failed-attention" and ended.completed_at is None
    page = twice.request("GET", "/")
    assert page.url.path == "/failed-attention" and "SPINE-ATTENTION" in page.text

    with services(app).sessions() as session:
        credentials.set_admin_password(session, PASSWORD)
    admin = client(app)
    admin.request("GET", "/admin/login")
    admin.post_form("/admin/login", {"password": PASSWORD})
    responses = pd.read_csv(io.BytesIO(admin.request("GET", "/admin/export.csv").content), keep_default_na=False)
    assert not responses.clip_id.str.startswith("attention").any()  # checks are not trials
    by_person = responses.groupby("participant_id").first()
    assert by_person.loc["attentive", "failed_attention_checks"] == 0 and not by_person.loc["attentive", "excluded"]
    assert by_person.loc["failed-once", "failed_attention_checks"] == 1
    assert "failed-attention" in by_person.loc["failed-once", "exclusion_reason"]
    reject = pd.read_csv(io.BytesIO(admin.request("GET", "/admin/export/reject.csv").content))
    assert list(reject.participant_id) == ["failed-twice"] and reject.reason[0] == "failed 2 of 2 attention checks"
    approve = admin.request("GET", "/admin/export/approve.json").json()
    assert sorted(row["participant_id"] for row in approve) == ["attentive", "failed-once"]
    dashboard = admin.request("GET", "/admin").text
    assert "attention checks failed</th><td>3<" in dashboard and "ended early: failed-attention</th><td>1<" in dashboard


# --- review and pay --------------------------------------------------------------------------


def test_review_lists_everyone_and_every_table_downloads_with_its_codebook(make_app) -> None:
    app = make_app({"bonus_amount": 0.5})
    with services(app).sessions() as session:
        credentials.set_admin_password(session, PASSWORD)
    done = client(app)
    start(done, "rev-done")
    while done.request("GET", "/trial").url.path == "/trial":
        done.answer()
    silent = client(app)
    silent.consent_and_check_screen(PROLIFIC_PID="rev-silent", STUDY_ID="S", SESSION_ID="SESS-9")  # answers nothing
    admin = client(app)
    admin.request("GET", "/admin/login")
    admin.post_form("/admin/login", {"password": PASSWORD})
    page = admin.request("GET", "/admin/participants")
    assert 'data-participant="rev-done"' in page.text and 'data-participant="rev-silent"' in page.text
    filtered = admin.request("GET", "/admin/participants", params={"status": "completed"})
    assert 'data-participant="rev-done"' in filtered.text and 'data-participant="rev-silent"' not in filtered.text
    assert admin.request("GET", "/admin/participants", params={"status": "nonsense"}).status_code == 400
    people = pd.read_csv(
        io.BytesIO(admin.request("GET", "/admin/export/participants.csv").content), keep_default_na=False
    )
    silent_row = people[people.participant_id == "rev-silent"].iloc[0]
    assert (silent_row.status, silent_row.answered, silent_row.session_id, silent_row.device_class) == (
        "in-progress",
        0,
        "SESS-9",
        "desktop",
    )
    bonus = admin.request("GET", "/admin/export/bonus.csv").text
    assert bonus == "rev-done,0.5\n"  # Prolific's bulk bonus format: id,amount without a header
    codebook = admin.request("GET", "/admin/export/codebook.json").json()
    described = {(row["table"], row["column"]) for row in codebook}
    for table in CODEBOOK:
        for fmt in ("csv", "json"):
            response = admin.request("GET", f"/admin/export/{table}.{fmt}")
            assert response.status_code == 200, (table, fmt)
        frame = pd.DataFrame(admin.request("GET", f"/admin/export/{table}.json").json())
        assert set(frame.columns) <= {column for t, column in described if t == table}, table
    events = pd.DataFrame(admin.request("GET", "/admin/export/events.json").json())
    assert {"play", "ended"} <= set(events.kind) and events.server_at.str.endswith("Z").all()


def test_the_trial_page_shows_progress_and_time_left(visitor) -> None:
    me = visitor()
    me.start("progress1")
    page = me.request("GET", "/trial").text
    assert '<progress id="progress-bar" value="0" max="3">' in page and "about 1 min left" in page
    me.answer()
    assert '<progress id="progress-bar" value="1" max="3">' in me.request("GET", "/trial").text


def test_abandoned_participants_leave_the_balance(make_app) -> None:
    app = make_app({"abandon_after_min": 30.0})
    first = client(app)
    first.consent_and_check_screen(PROLIFIC_PID="gone1", STUDY_ID="S")
    gone = rows(app, Participant, participant_key="gone1")[0]
    second = client(app)
    second.consent_and_check_screen(PROLIFIC_PID="fresh1", STUDY_ID="S")
    assert rows(app, Participant, participant_key="fresh1")[0].variant != gone.variant  # gone1 still counts
    with services(app).sessions() as session:
        session.execute(
            update(Participant).where(Participant.id == gone.id).values(assigned_at=utcnow() - timedelta(minutes=31))
        )
        session.commit()
    third = client(app)
    third.consent_and_check_screen(PROLIFIC_PID="fresh2", STUDY_ID="S")
    assert rows(app, Participant, participant_key="fresh2")[0].variant == gone.variant  # idle 31 min: its place is free


def test_without_the_download_ended_is_refused_on_both_databases(app, visitor) -> None:
    bot = visitor()
    page = bot.start("bot-both")
    event(bot, page["clip-id"], "play")
    clock(app).advance(0.2)  # well past this study's 0.05 x 2 s
    assert event(bot, page["clip-id"], "ended").json()["kind"] == "unwatched"
    assert bot.post_json("/api/answer", answer_body(page)).status_code == 409


def test_the_codebook_describes_every_responses_column() -> None:
    from contracts.responses import EXPORT_COLUMNS

    assert tuple(CODEBOOK["responses"]) == EXPORT_COLUMNS


def test_trap_triads_from_the_manifest_are_checked_by_their_broken_robot(stimuli: Path, tmp_path: Path) -> None:
    """A manifest's `attention` clips (rendered by the stimuli stage) are used before instructed items."""
    copy = tmp_path / "traps"
    shutil.copytree(stimuli, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["attention"] = [
        {**manifest["practice"], "clip_id": f"trap-fallen-{n}", "triad": "attention", "broken_panel": panel}
        for n, panel in ((1, "R"), (2, "L"))
    ]
    (copy / "manifest.json").write_text(json.dumps(manifest))
    (copy / "study.toml").write_text(study_toml({}, attention="[survey.attention]\ncount = 2\nfail_limit = 2\n\n"))
    app = create_app(SurveyConfig(f"sqlite:///{tmp_path / 'traps.db'}", copy, copy / "study.toml"))
    try:
        me = client(app)
        start(me, "trapped")
        checks = 0
        while (page := me.request("GET", "/trial")).url.path == "/trial":
            data = participant_page_data(page.text)
            if data.get("check") != "trap":
                assert me.answer(most="L", least="M").status_code == 200
                continue
            assert "has fallen over or does not move" in page.text
            broken = {"trap-fallen-1": "R", "trap-fallen-2": "L"}[data["clip-id"]]
            least = broken if checks == 0 else next(panel for panel in "LMR" if panel != broken)  # pass, then fail
            most = next(panel for panel in "LMR" if panel != least)
            me.watch(data["clip-id"])
            assert me.post_json("/api/answer", answer_body(data, most, least, most)).status_code == 200
            checks += 1
        assert checks == 2
        person = rows(app, Participant, participant_key="trapped")[0]
        assert person.completed_at is not None  # one trap passed, one failed: below fail_limit
        with services(app).sessions() as session:
            from survey_app.store import attention_results

            assert attention_results(session)[person.id] == (2, 1)
    finally:
        services(app).engine.dispose()


# --- every limit has a way on -----------------------------------------------------------------


def test_the_event_limit_offers_the_trial_again_and_the_participant_finishes(make_app) -> None:
    app = make_app({"max_events_per_trial": 10})
    me = client(app)
    page = start(me, "limited1")
    for _ in range(10):
        assert event(me, page["clip-id"], "pause").status_code == 200
    limited = event(me, page["clip-id"], "play")
    assert limited.status_code == 429 and limited.json()["retry"] and "Try again" in limited.json()["error"]
    assert me.post_json("/api/answer", answer_body(page)).status_code == 409  # not watched: the answer waits
    again = me.post_json("/api/retry", {"clip_id": page["clip-id"]})
    assert again.status_code == 200 and again.json()["next"] == "/trial"
    me.watch(page["clip-id"])  # the limit counts afresh
    assert me.post_json("/api/answer", answer_body(page)).status_code == 200
    person = rows(app, Participant, participant_key="limited1")[0]
    kinds = [
        e.kind for a in rows(app, Assignment, participant_id=person.id) for e in rows(app, Event, assignment_id=a.id)
    ]
    assert kinds.count("retry") == 1  # the admin sees the attempt


def test_a_stall_earns_the_technical_problem_code_only_after_max_stall_s_on_the_server_clock(make_app) -> None:
    app = make_app({"max_stall_s": 20.0})
    me = client(app)
    page = start(me, "stalled1")
    url = SOURCE.search(me.request("GET", "/trial").text).group(1)
    me.request("GET", url, headers={"Range": "bytes=0-999"})  # the clip began to arrive, then stopped
    with services(app).sessions() as session:
        clock(app).stop(session)  # from here on the clock moves only when the test says
    assert event(me, page["clip-id"], "play").status_code == 200
    assert event(me, page["clip-id"], "waiting").status_code == 200
    clock(app).advance(12.0)
    early = me.post_json("/api/problem", {"clip_id": page["clip-id"], "reason": "stalled"})
    assert early.status_code == 409 and early.json()["kind"] == "unearned"
    assert early.json()["wait_s"] == pytest.approx(8.0, abs=0.001)  # the page asks again after this
    clock(app).advance(early.json()["wait_s"])
    reported = me.post_json("/api/problem", {"clip_id": page["clip-id"], "reason": "stalled"})
    assert reported.status_code == 200
    assert rows(app, Participant, participant_key="stalled1")[0].ended_reason == "technical-problem:stalled"


def test_a_retry_counts_failures_afresh_and_a_problem_without_bytes_is_shown_to_the_admin(make_app) -> None:
    app = make_app({"max_playback_failures": 2})
    with services(app).sessions() as session:
        credentials.set_admin_password(session, PASSWORD)
    me = client(app)
    page = start(me, "retried1")
    for _ in range(2):
        event(me, page["clip-id"], "error")
    refused = me.post_json("/api/problem", {"clip_id": page["clip-id"], "reason": "error"})
    assert refused.status_code == 409 and refused.json()["retry"]  # nothing of the clip was delivered
    assert me.post_json("/api/retry", {"clip_id": page["clip-id"]}).status_code == 200
    me.request("GET", SOURCE.search(me.request("GET", "/trial").text).group(1))
    event(me, page["clip-id"], "error")
    one = me.post_json("/api/problem", {"clip_id": page["clip-id"], "reason": "error"})
    assert one.status_code == 409  # one failure since the retry, two needed
    event(me, page["clip-id"], "error")
    assert me.post_json("/api/problem", {"clip_id": page["clip-id"], "reason": "error"}).status_code == 200
    admin = client(app)
    admin.request("GET", "/admin/login")
    admin.post_form("/admin/login", {"password": PASSWORD})
    logged = pd.DataFrame(admin.request("GET", "/admin/export/events.json").json())
    mine = logged[logged.participant_id == "retried1"]
    assert list(mine.kind).count("problem-refused") == 2 and "technical-problem" in set(mine.kind)
    assert "technical problems refused (Try again offered)</th><td>2<" in admin.request("GET", "/admin").text
