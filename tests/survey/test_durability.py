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

from contracts.questionnaire import parse_answers
from spinestudy.questionnaires import Block
from spinestudy.study import load_study
from survey_app.config import SurveyConfig
from survey_app.db import make_engine, session_factory
from survey_app.models import Participant, QuestionnaireAnswer, QuestionnaireResponse, Stimulus, TrialResponse
from survey_app.simulate import Outcome, take_part
from tests.survey.conftest import Server
from tests.survey.questionnaire_study import write_study

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def survey_config(db_url: str, stimuli, tmp_path_factory: pytest.TempPathFactory) -> SurveyConfig:
    """The test study with a questionnaire page before the trials and one after them."""
    study = write_study(tmp_path_factory.mktemp("durability-study"))
    return SurveyConfig(database_url=db_url, stimuli_dir=stimuli, study_file=study)


@pytest.fixture(scope="module")
def server(survey_config: SurveyConfig) -> Iterator[Server]:
    running = Server(survey_config, workers=2, threads=4)
    running.start()
    yield running
    running.stop()


def random_choices(rng: np.random.Generator):
    def choose(_clip_id: str) -> tuple[str, str, str, str]:
        most, least, interact = rng.choice(["L", "M", "R"], size=3)
        return str(most), str(least), str(interact), ""

    return choose


def run_participants(
    url: str, prefix: str, n: int, duplicate_share: float, blocks: dict[str, Block] | None = None
) -> list[Outcome]:
    def one(i: int) -> Outcome:
        rng = np.random.default_rng(i)
        with httpx.Client(base_url=url, timeout=10.0) as http:
            return take_part(
                http, f"{prefix}{i}", random_choices(rng), rng, duplicate_share, retry_for_s=90, questionnaires=blocks
            )

    with ThreadPoolExecutor(max_workers=n) as pool:
        return list(pool.map(one, range(n)))


def stored_answers(database_url: str, prefix: str) -> list[tuple[str, str, str, str, str]]:
    engine = make_engine(database_url)
    with session_factory(engine, "read")() as session:  # counting only: never queue for the writers' lock
        rows = session.execute(
            select(
                Participant.participant_key,
                Stimulus.clip_id,
                TrialResponse.most_natural,
                TrialResponse.least_natural,
                TrialResponse.interact,
            )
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


def assert_each_acknowledged_page_stored_once(
    outcomes: list[Outcome], database_url: str, prefix: str, blocks: dict[str, Block]
) -> None:
    """Every questionnaire page acknowledged (its post redirected on) is stored once, with the answers sent."""
    engine = make_engine(database_url)
    with session_factory(engine, "read")() as session:
        found = session.execute(
            select(
                Participant.participant_key,
                QuestionnaireResponse.occasion,
                QuestionnaireResponse.block,
                QuestionnaireAnswer.item,
                QuestionnaireAnswer.value,
            )
            .join(QuestionnaireResponse, QuestionnaireResponse.participant_id == Participant.id)
            .join(QuestionnaireAnswer, QuestionnaireAnswer.response_id == QuestionnaireResponse.id)
            .where(Participant.participant_key.startswith(prefix))
        ).all()
    engine.dispose()
    stored: dict[tuple[str, str], dict[str, str]] = {}
    for pid, occasion, block, item, value in found:
        stored.setdefault((pid, f"{occasion}/{block}"), {})[item] = value
    assert len(found) == sum(len(answers) for answers in stored.values())  # no item stored twice
    sent = {
        (o.participant_id, page): {a.item: a.value for a in parse_answers(blocks[page.split("/")[1]], fields)}
        for o in outcomes
        for page, fields in o.questionnaires.items()
    }
    assert stored == sent


PARTICIPANTS = 200
KILLS_AT = (150, 350, 550)  # stored answers at which the whole server is SIGKILLed; 200 x 4 = 800 in all


def test_two_hundred_participants_through_three_sigkills_lose_and_double_nothing(
    server: Server, survey_config: SurveyConfig
) -> None:
    """200 concurrent participants who download every clip in full and answer a questionnaire page before and one
    after the trials, a third of answers and pages re-posted (retries and stale pages), three SIGKILLs of gunicorn's
    master and workers mid-load: every acknowledged answer and page is stored exactly once (and the server believed
    each `ended` only for a clip it delivered whole)."""
    engine = make_engine(survey_config.database_url)
    results: list[Outcome] = []
    blocks = load_study(survey_config.study_file).survey.questionnaires
    load = threading.Thread(
        target=lambda: results.extend(run_participants(server.url, "kill", PARTICIPANTS, 0.3, blocks))
    )
    load.start()
    count = select(func.count(TrialResponse.id)).join(Participant).where(Participant.participant_key.startswith("kill"))
    stored_at_kills = []
    with session_factory(engine, "read")() as session:  # counting only: never queue for the writers' lock
        for threshold in KILLS_AT:
            deadline = time.monotonic() + 120
            while (stored := session.scalar(count)) < threshold:
                assert time.monotonic() < deadline and load.is_alive(), "the load stalled"
                session.rollback()
                time.sleep(0.02)
            session.rollback()
            server.kill()
            stored_at_kills.append(stored)
            server.start()
    engine.dispose()
    load.join(timeout=300)
    assert not load.is_alive()
    assert all(o.completed for o in results)
    assert sum(o.errors for o in results) == 0, [problem for o in results for problem in o.problems]
    smallest = min(path.stat().st_size for path in (survey_config.stimuli_dir / "clips").glob("*.webm"))
    assert all(o.downloaded_bytes >= 4 * smallest for o in results)  # every clip read in full from the server
    acknowledged = sum(len(o.acknowledged) for o in results)
    assert stored_at_kills[-1] < acknowledged == PARTICIPANTS * 4  # practice + 3 trials each; killed mid-load
    assert_each_acknowledged_answer_stored_once(results, stored_answers(survey_config.database_url, "kill"))
    assert all(len(o.questionnaires) == 2 for o in results)  # a page before the trials, one after
    assert_each_acknowledged_page_stored_once(results, survey_config.database_url, "kill", blocks)
