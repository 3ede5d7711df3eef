"""A block asked per strategy (Godspeed) on SQLite and PostgreSQL: after the trials each strategy's robot alone,
in a seeded random order per participant, watched to its end as the server verifies for a trial (the same
media path, the same events), then rated; a rating before the end, or of a robot already rated, stores nothing."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from flask import Flask

from contracts.manifest import load_manifest
from contracts.preferences import draw_choices, parse_preferences
from spinestudy.study import load_study
from survey_app import simulate, store
from survey_app.config import SurveyConfig
from survey_app.context import services
from survey_app.export import questionnaire_frame
from survey_app.simulate import SOURCE
from tests.shared import build_once
from tests.survey.conftest import STRATEGIES, Visitor, database_digest
from tests.survey.questionnaire_study import build_solo_stimuli, write_godspeed_study

RATE = "/questionnaire/after/godspeed"
CLOSING = "/questionnaire/after/closing"
RATED = re.compile(r'<section id="rated" data-clip-id="([^"]+)"')
KEY = re.compile(r'name="idempotency_key" value="([^"]+)"')
ROBOTS = ("fixed", *STRATEGIES)


@pytest.fixture(scope="module")
def survey_config(db_url: str, tmp_path_factory: pytest.TempPathFactory) -> SurveyConfig:
    stimuli = build_once(tmp_path_factory, "survey-stimuli-solo", build_solo_stimuli)
    study = write_godspeed_study(tmp_path_factory.mktemp("godspeed-study"))
    return SurveyConfig(database_url=db_url, stimuli_dir=stimuli, study_file=study)


def through_the_trials(me: Visitor, pid: str) -> None:
    me.start(pid)
    for _ in range(3):
        assert me.answer().json()["next"] == "/trial"


def watch_solo(me: Visitor, page: str) -> str:
    """Download and play the page's robot until the server believes its end, as solo.js does."""
    clip_id = RATED.search(page).group(1)  # type: ignore[union-attr]
    me.request("GET", SOURCE.search(page).group(1))  # type: ignore[union-attr]
    assert me.post_json("/api/event", {"clip_id": clip_id, "kind": "play", "media_time_s": 0.0}).status_code == 200
    ended = me.post_json("/api/event", {"clip_id": clip_id, "kind": "ended", "media_time_s": 2.0})
    while ended.status_code == 409 and ended.json().get("wait_s", 0) > 0:
        me.wait(ended.json()["wait_s"])
        ended = me.post_json("/api/event", {"clip_id": clip_id, "kind": "ended", "media_time_s": 2.0})
    assert ended.status_code == 200, ended.text
    return clip_id


def test_each_robot_is_watched_then_rated_once_in_a_seeded_order(app: Flask, visitor) -> None:
    me: Visitor = visitor()
    through_the_trials(me, "g-one")
    page = me.request("GET", "/trial")
    assert page.url.path == RATE and "4 robots left to rate" in page.text
    shown = []
    for left in range(4, 0, -1):
        page = me.request("GET", RATE)
        clip_id = RATED.search(page.text).group(1)  # type: ignore[union-attr]
        key = KEY.search(page.text).group(1)  # type: ignore[union-attr]
        answer = {
            "idempotency_key": key,
            "clip_id": clip_id,
            "animacy_dead_alive": "4",
            "likeability_dislike_like": "2",
        }
        before = database_digest(app, skip=("event", "media_delivery", "assignment"))
        early = me.post_form(RATE, answer)  # not watched yet
        assert early.status_code == 400 and "watch the video to its end" in early.text
        assert database_digest(app, skip=("event", "media_delivery", "assignment")) == before
        assert watch_solo(me, page.text) == clip_id
        as_trial = {
            "clip_id": clip_id,
            "idempotency_key": key,
            "most_natural": "L",
            "least_natural": "R",
            "interact": "L",
        }
        assert me.post_json("/api/answer", as_trial).status_code == 409  # not a trial: rated on its page only
        moved = me.post_form(RATE, answer)
        assert moved.url.path == (RATE if left > 1 else CLOSING)
        if left > 1:
            stale = me.post_form(RATE, {**answer, "idempotency_key": "a-fresh-key-0123456789"})
            assert RATED.search(stale.text).group(1) != clip_id  # type: ignore[union-attr]
        shown.append(clip_id)
    assert sorted(shown) == sorted(f"solo-walk-{name}" for name in ROBOTS)
    closing = me.request("GET", CLOSING).text
    assert me.post_form(CLOSING, {"idempotency_key": KEY.search(closing).group(1)}).url.path == "/complete"  # type: ignore[union-attr]
    study = services(app).study
    with services(app).read_sessions() as session:
        frame = questionnaire_frame(session, study.name, study.survey.questionnaires)
        participant = next(p for p in store.participants(session) if p.participant_key == "g-one")
        order = [a.stimulus.clip_id for a in participant.assignments if a.trial_index >= store.SOLO_INDEX]
    rated = frame[(frame.participant_id == "g-one") & (frame.block == "godspeed")]
    assert order == shown  # the stored, seeded order is the order shown
    assert sorted(rated.strategy.unique()) == sorted(ROBOTS) and len(rated) == 8
    assert rated.groupby("strategy").value_number.apply(list).map(sorted).tolist() == [[2.0, 4.0]] * 4


def test_the_orders_differ_between_participants_and_the_trial_count_leaves_the_robots_out(app: Flask, visitor) -> None:
    orders = set()
    for n in range(4):
        me: Visitor = visitor()
        first = me.start(f"g-order-{n}")
        assert "Video 1 of 3" in me.request("GET", "/trial").text and first
        with services(app).read_sessions() as session:
            participant = next(p for p in store.participants(session) if p.participant_key == f"g-order-{n}")
            orders.add(tuple(a.stimulus.clip_id for a in participant.assignments if a.trial_index >= store.SOLO_INDEX))
    assert len(orders) > 1


def test_simulated_participants_rate_every_robot_offline(app: Flask, survey_config: SurveyConfig) -> None:
    study = load_study(survey_config.study_file)
    prefs = parse_preferences({"utilities": {"fixed": 0.0, "stiffness": 1.0, "foot": 0.5, "time-real": 2.0}})
    with services(app).sessions() as session:
        sid = services(app).study_id
        simulate.simulate_db(session, sid, load_manifest(survey_config.stimuli_dir), prefs, 2, seed=3, study=study)
        frame = questionnaire_frame(session, study.name, study.survey.questionnaires)
        done = [p.completed_at for p in store.participants(session) if p.participant_key.startswith("sim3x")]
    rated = frame[frame.participant_id.str.startswith("sim3x") & (frame.block == "godspeed")]
    assert len(rated) == 2 * 4 * 2 and all(done)


def test_a_study_asking_per_strategy_without_the_clips_does_not_start(stimuli: Path, tmp_path: Path) -> None:
    from spinestudy.errors import SpineStudyError
    from survey_app.app import create_app

    study = write_godspeed_study(tmp_path)
    with pytest.raises(SpineStudyError, match="no single-robot walk clip of fixed, stiffness, foot, time-real"):
        create_app(SurveyConfig(f"sqlite:///{tmp_path / 's.db'}", stimuli, study))


def test_a_simulated_participant_over_http_watches_and_rates_every_robot(app: Flask, survey_config) -> None:
    import httpx
    import numpy as np

    study = load_study(survey_config.study_file)
    manifest = load_manifest(survey_config.stimuli_dir)
    prefs = parse_preferences({"utilities": {"fixed": 0.0, "stiffness": 1.0, "foot": 0.5, "time-real": 2.0}})
    blocks = study.survey.questionnaires
    with httpx.Client(transport=httpx.WSGITransport(app=app), base_url="http://testserver") as http:
        outcome = simulate.take_part(
            http,
            "g-http",
            simulate.preference_chooser(manifest, draw_choices(manifest.clips, prefs, 1, np.random.default_rng(1)), 0),
            np.random.default_rng(3),
            duplicate_share=1.0,  # every page posted again, with its key and with a fresh one
            retry_for_s=0,
            questionnaires=blocks,
            rate=simulate.preference_rating(manifest, prefs, blocks),
        )  # fmt: skip
    assert outcome.completed and outcome.errors == 0, outcome.problems
    assert sorted(outcome.questionnaires) == sorted(
        [*(f"after/godspeed/solo-walk-{name}" for name in ROBOTS), "after/closing"]
    )
    with services(app).read_sessions() as session:
        frame = questionnaire_frame(session, study.name, blocks)
    assert len(frame[(frame.participant_id == "g-http") & (frame.block == "godspeed")]) == 8  # stored once each
