"""No acknowledged answer is lost or double-counted: concurrent participants and a SIGKILLed server.

The survey runs under gunicorn as a real subprocess on 127.0.0.1, on SQLite
and on PostgreSQL; participants are simulated browsers over HTTP.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import httpx
import numpy as np
import pytest
from sqlalchemy import func, select

from survey_app.config import SurveyConfig
from survey_app.db import make_engine, session_factory
from survey_app.models import Participant, Stimulus, TrialResponse
from survey_app.simulate import Outcome, take_part
from tests.survey.conftest import Server

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def server(survey_config: SurveyConfig) -> Iterator[Server]:
    running = Server(survey_config, workers=2)
    running.start()
    yield running
    running.stop()


def random_choices(rng: np.random.Generator):
    def choose(_clip_id: str) -> tuple[str, str, str, str]:
        most, least, interact = rng.choice(["L", "M", "R"], size=3)
        return str(most), str(least), str(interact), ""

    return choose


def run_participants(url: str, prefix: str, n: int, duplicate_share: float) -> list[Outcome]:
    def one(i: int) -> Outcome:
        rng = np.random.default_rng(i)
        with httpx.Client(base_url=url, timeout=10.0) as http:
            return take_part(http, f"{prefix}{i}", random_choices(rng), rng, duplicate_share, retry_for_s=60)

    with ThreadPoolExecutor(max_workers=n) as pool:
        return list(pool.map(one, range(n)))


def stored_answers(database_url: str, prefix: str) -> list[tuple[str, str, str, str, str]]:
    engine = make_engine(database_url)
    with session_factory(engine)() as session:
        rows = session.execute(
            select(Participant.participant_key, Stimulus.clip_id, TrialResponse.most_natural,
                   TrialResponse.least_natural, TrialResponse.interact)
            .join(Participant, TrialResponse.participant_id == Participant.id)
            .join(Stimulus, TrialResponse.stimulus_id == Stimulus.id)
            .where(Participant.participant_key.startswith(prefix))
        )
        found = [tuple(row) for row in rows]
    engine.dispose()
    return found  # type: ignore[return-value]


def assert_each_acknowledged_answer_stored_once(outcomes: list[Outcome], stored: list[tuple[str, ...]]) -> None:
    acknowledged = {(o.participant_id, clip): choices for o in outcomes for clip, choices in o.acknowledged.items()}
    keys = [(pid, clip) for pid, clip, *_ in stored]
    assert len(keys) == len(set(keys)), "an answer was stored twice"
    by_key = {(pid, clip): tuple(choices) for pid, clip, *choices in stored}
    missing = [key for key in acknowledged if key not in by_key]
    assert not missing, f"acknowledged but not stored: {missing[:5]}"
    assert all(by_key[key] == choices for key, choices in acknowledged.items())
    assert set(by_key) == set(acknowledged)  # nothing stored that was never acknowledged either


def test_fifty_concurrent_participants_with_retries_and_duplicates(server: Server, survey_config: SurveyConfig) -> None:
    outcomes = run_participants(server.url, "conc", 50, duplicate_share=0.5)
    assert all(o.completed for o in outcomes)
    assert sum(o.errors for o in outcomes) == 0
    assert sum(len(o.acknowledged) for o in outcomes) == 50 * 4  # practice + 3 trials each
    assert_each_acknowledged_answer_stored_once(outcomes, stored_answers(survey_config.database_url, "conc"))


def test_sigkill_mid_load_loses_no_acknowledged_answer(server: Server, survey_config: SurveyConfig) -> None:
    engine = make_engine(survey_config.database_url)
    results: list[Outcome] = []
    load = threading.Thread(target=lambda: results.extend(run_participants(server.url, "kill", 30, duplicate_share=0.3)))
    load.start()
    deadline = time.monotonic() + 30
    count = select(func.count(TrialResponse.id)).join(Participant).where(Participant.participant_key.startswith("kill"))
    with session_factory(engine)() as session:
        while (stored_at_kill := session.scalar(count)) < 30:
            assert time.monotonic() < deadline, "the load never got going"
            session.rollback()
            time.sleep(0.02)
        server.kill()
    engine.dispose()
    time.sleep(0.5)
    server.start()
    load.join(timeout=120)
    assert not load.is_alive()
    assert all(o.completed for o in results)
    assert stored_at_kill < sum(len(o.acknowledged) for o in results) == 30 * 4  # killed mid-load
    assert_each_acknowledged_answer_stored_once(results, stored_answers(survey_config.database_url, "kill"))
