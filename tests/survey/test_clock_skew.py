"""App hosts whose clocks disagree by ±120 s, on one database: the database's clock decides.

Two gunicorn servers share one database (the documented production shape);
one runs 120 s fast, the other 120 s slow (SPINESTUDY_CLOCK_SKEW_S moves every
reading of the app's own clock). A participant's requests alternate between
them. On the app's clocks the fast host would believe an `ended` 0.2 s after a
play on the slow one, and the slow host would refuse a real watch and store a
negative answer latency; on the database's clock neither happens.
"""

from __future__ import annotations

from collections.abc import Iterator
from datetime import timedelta
from http.cookiejar import CookieJar

import httpx
import pytest
from sqlalchemy import select

from survey_app.config import SurveyConfig
from survey_app.db import make_engine, session_factory
from survey_app.models import Assignment, Participant, TrialResponse
from survey_app.simulate import SOURCE
from tests.survey.conftest import Server, Visitor, participant_page_data

pytestmark = pytest.mark.slow

SKEW_S = 120.0


@pytest.fixture(scope="module")
def hosts(survey_config: SurveyConfig, tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Server, Server]]:
    folder = tmp_path_factory.mktemp("skew")
    study = folder / "study.toml"
    study.write_text(
        survey_config.study_file.read_text().replace("min_watch_fraction = 0.05", "min_watch_fraction = 0.9")
    )
    config = SurveyConfig(survey_config.database_url, survey_config.stimuli_dir, study)
    fast = Server(config, workers=1, threads=2, env={"SPINESTUDY_CLOCK_SKEW_S": str(SKEW_S)})
    slow = Server(config, workers=1, threads=2, env={"SPINESTUDY_CLOCK_SKEW_S": str(-SKEW_S)})
    fast.start()
    slow.start()
    yield fast, slow
    fast.stop()
    slow.stop()


def test_hosts_with_skewed_clocks_neither_shorten_nor_block_a_watch(
    hosts: tuple[Server, Server], survey_config: SurveyConfig
) -> None:
    fast_host, slow_host = hosts
    cookies = CookieJar()  # one browser; the load balancer sends each request to either host
    with (
        httpx.Client(base_url=fast_host.url, cookies=cookies) as fast_http,
        httpx.Client(base_url=slow_host.url, cookies=cookies) as slow_http,
    ):
        fast, slow = Visitor(fast_http, retry_for_s=30), Visitor(slow_http, retry_for_s=30)
        fast.consent_and_check_screen(PROLIFIC_PID="skewed1", STUDY_ID="S", SESSION_ID="X")
        slow.csrf = fast.csrf
        slow.request("GET", "/start-practice")
        page = fast.request("GET", "/trial").text
        slow.csrf = fast.csrf
        clip_id = participant_page_data(page)["clip-id"]
        assert len(fast.request("GET", SOURCE.search(page).group(1)).content) > 0  # type: ignore[union-attr]
        body = {"clip_id": clip_id, "kind": "play", "media_time_s": 0.0}
        assert slow.post_json("/api/event", body).status_code == 200
        too_soon = fast.post_json("/api/event", {**body, "kind": "ended"})  # 240 s later on the app's clocks
        assert too_soon.status_code == 409 and too_soon.json()["kind"] == "unwatched"
        assert 0 < too_soon.json()["wait_s"] <= 1.8  # 0.9 x the 2 s clip, counted from the play

        engine = make_engine(survey_config.database_url)
        try:
            with session_factory(engine)() as session:  # the watch time passes: the recorded times move back 2 s
                person = session.scalars(select(Participant).filter_by(participant_key="skewed1")).one()
                practice = session.scalars(
                    select(Assignment).where(Assignment.participant_id == person.id, Assignment.trial_index == -1)
                ).one()
                assert practice.started_at is not None and practice.play_started_at is not None
                practice.started_at -= timedelta(seconds=2)
                practice.play_started_at -= timedelta(seconds=2)
                session.commit()
            watched = slow.post_json("/api/event", {**body, "kind": "ended"})  # 240 s earlier on the app's clocks
            assert watched.status_code == 200, watched.text
            answer = {
                "clip_id": clip_id,
                "idempotency_key": participant_page_data(page)["key"],
                "most_natural": "L",
                "least_natural": "R",
                "interact": "L",
            }
            assert fast.post_json("/api/answer", answer).status_code == 200
            with session_factory(engine, "read")() as session:
                assignment = session.scalars(
                    select(Assignment).where(Assignment.participant_id == person.id, Assignment.trial_index == -1)
                ).one()
                stored = session.scalars(select(TrialResponse).filter_by(assignment_id=assignment.id)).one()
                assert assignment.started_at is not None and assignment.play_started_at is not None
                assert assignment.first_ended_at is not None
                times = [
                    assignment.started_at,
                    assignment.play_started_at,
                    assignment.first_ended_at,
                    stored.answered_at,
                ]
                assert times == sorted(times)  # page, play, end, answer in order: no negative latency
                assert (stored.answered_at - assignment.first_ended_at) < timedelta(seconds=SKEW_S)
        finally:
            engine.dispose()
