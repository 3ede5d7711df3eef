"""Questionnaire pages before and after the trials, on SQLite and PostgreSQL: shown in order, refused item by
item with nothing stored, stored once per page whatever is re-posted, exported as a tidy table with its codebook."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from flask import Flask
from hypothesis import given
from hypothesis import strategies as st

from contracts.manifest import load_manifest
from contracts.preferences import parse_preferences
from contracts.questionnaire import QUESTIONNAIRE_COLUMNS
from spinestudy.cli import cli
from spinestudy.study import load_study
from survey_app import simulate, store
from survey_app.config import SurveyConfig
from survey_app.context import services
from survey_app.export import questionnaire_frame
from survey_app.participant_review import CODEBOOK
from tests.survey.conftest import Visitor, database_digest
from tests.survey.questionnaire_study import write_study
from tests.survey.test_fuzz import FUZZ, check, nasty_text, post_raw, raw_query

KEY = re.compile(r'name="idempotency_key" value="([^"]+)"')
ERROR = re.compile(r'<p class="error" id="error-([a-z_]+)">([^<]+)</p>')
ABOUT_YOU = "/questionnaire/before/about_you"
AFTER = "/questionnaire/after/after_trials"
GOOD = {"age": "34", "pets:1": "on", "pets:3": "on", "robots": "2", "gender": "Prefer to self-describe",
        "gender:detail": "agender"}  # fmt: skip


@pytest.fixture(scope="module")
def survey_config(db_url: str, stimuli: Path, tmp_path_factory: pytest.TempPathFactory) -> SurveyConfig:
    study = write_study(tmp_path_factory.mktemp("questionnaire-study"))
    return SurveyConfig(database_url=db_url, stimuli_dir=stimuli, study_file=study)


def page_key(response) -> str:
    return KEY.search(response.text).group(1)  # type: ignore[union-attr]


def rows(app: Flask, pid: str) -> pd.DataFrame:
    study = services(app).study
    with services(app).read_sessions() as session:
        frame = questionnaire_frame(session, study.name, study.survey.questionnaires)
    return frame[frame.participant_id == pid].reset_index(drop=True)


def test_each_page_is_checked_item_by_item_stored_once_and_the_last_completes_the_study(app: Flask, visitor) -> None:
    me: Visitor = visitor()
    first = me.consent_and_check_screen(PROLIFIC_PID="q-one", STUDY_ID="S", SESSION_ID="X")
    assert first.url.path == ABOUT_YOU  # before the instructions
    assert me.request("GET", "/instructions").url.path == ABOUT_YOU  # no way round it
    key = page_key(first)
    before = database_digest(app)
    bad = me.post_form(ABOUT_YOU, {"idempotency_key": key, "age": "150", "pets:9": "on", "gender": "<b>x</b>"})
    assert bad.status_code == 400 and bad.url.path == ABOUT_YOU
    assert dict(ERROR.findall(bad.text)) == {
        "age": "must be between 18 and 99",
        "gender": "must be one of the options shown",
        "pets": "please answer this question",
        "robots": "please answer this question",
    }
    assert "unknown field &#39;pets:9&#39;: no such item" in bad.text  # and the page says why, escaped
    assert 'value="150"' in bad.text  # what was typed is kept
    assert database_digest(app) == before
    assert me.post_form(ABOUT_YOU, {"idempotency_key": key, **GOOD}).url.path == "/instructions"
    assert me.post_form(ABOUT_YOU, {"idempotency_key": key, **GOOD}).url.path == "/instructions"  # a retry
    stale = me.post_form(ABOUT_YOU, {"idempotency_key": "fresh-key-0123456789", **GOOD, "age": "50"})
    assert stale.url.path == "/instructions"
    assert list(rows(app, "q-one").value) == ["34", "Prefer to self-describe", "Dogs|None of these", "2"]
    me.request("GET", "/start-practice")
    assert me.answer().status_code == 200
    last = [me.answer().json() for _ in range(3)][-1]
    assert last["completed"] is False and me.request("GET", last["next"]).url.path == AFTER
    after = me.request("GET", AFTER)
    assert me.post_form(AFTER, {"idempotency_key": page_key(after), "lively": "9"}).status_code == 400
    done = me.post_form(AFTER, {"idempotency_key": page_key(after), "lively": "5", "comment": " =1+1 "})
    assert done.url.path == "/complete"
    frame = rows(app, "q-one")
    assert list(frame.columns) == list(QUESTIONNAIRE_COLUMNS) == list(CODEBOOK["questionnaires"])
    assert frame[["block", "occasion", "item", "item_type", "value", "detail"]].values.tolist() == [
        ["about_you", "before", "age", "number", "34", ""],
        ["about_you", "before", "gender", "single", "Prefer to self-describe", "agender"],
        ["about_you", "before", "pets", "multiple", "Dogs|None of these", ""],
        ["about_you", "before", "robots", "likert", "2", ""],
        ["after_trials", "after", "lively", "differential", "5", ""],
        ["after_trials", "after", "comment", "text", "=1+1", ""],
    ]
    assert frame.value_number.tolist()[:1] == [34.0] and frame.value_number.tolist()[3:5] == [2.0, 5.0]
    assert frame.value_number.isna().tolist() == [False, True, True, False, False, True]


def test_the_export_writes_the_tidy_table_as_csv_and_parquet(app: Flask, visitor, survey_config, tmp_path) -> None:
    me: Visitor = visitor()
    page = me.consent_and_check_screen(PROLIFIC_PID="q-export", STUDY_ID="S", SESSION_ID="X")
    me.post_form(ABOUT_YOU, {"idempotency_key": page_key(page), **GOOD, "age": "", "age:prefer-not": "on"})
    for suffix in ("csv", "parquet"):
        out = tmp_path / f"questionnaires.{suffix}"
        args = ["survey", "export", "--db", survey_config.database_url, "--study", str(survey_config.study_file)]
        done = CliRunner().invoke(cli, [*args, "--out", str(tmp_path / "r.csv"), "--questionnaires", str(out)])
        assert done.exit_code == 0, done.output
        frame = pd.read_csv(out, keep_default_na=False) if suffix == "csv" else pd.read_parquet(out)
        mine = frame[frame.participant_id == "q-export"]
        assert list(frame.columns) == list(QUESTIONNAIRE_COLUMNS)
        assert mine.value.tolist() == ["prefer-not-to-say", "Prefer to self-describe", "Dogs|None of these", "2"]
    assert f"questionnaire answers to {out}" in done.output
    refused = CliRunner().invoke(cli, [*args, "--out", str(tmp_path / "r.csv"), "--questionnaires", "q.xlsx"])
    assert refused.exit_code != 0 and "must end in .csv or .parquet, not 'q.xlsx'" in refused.output


def test_withdrawal_deletes_the_questionnaire_answers(app: Flask, visitor) -> None:
    me: Visitor = visitor()
    page = me.consent_and_check_screen(PROLIFIC_PID="q-gone", STUDY_ID="S", SESSION_ID="X")
    me.post_form(ABOUT_YOU, {"idempotency_key": page_key(page), **GOOD})
    assert len(rows(app, "q-gone")) == 4
    with services(app).sessions() as session:
        store.withdraw(session, services(app).study_id, "q-gone", "cli")
        session.commit()
    assert rows(app, "q-gone").empty


def test_simulated_participants_answer_every_block_offline(app: Flask, survey_config: SurveyConfig) -> None:
    study = load_study(survey_config.study_file)
    prefs = parse_preferences({"utilities": {"fixed": 0.0, "stiffness": 1.0, "foot": 0.5, "time-real": 2.0}})
    manifest = load_manifest(survey_config.stimuli_dir)
    with services(app).sessions() as session:
        sid = services(app).study_id
        simulate.simulate_db(session, sid, manifest, prefs, 3, seed=7, study=study)
        frame = questionnaire_frame(session, study.name, study.survey.questionnaires)
        people = [p for p in store.participants(session) if p.participant_key.startswith("sim7x")]
    simulated = frame[frame.participant_id.str.startswith("sim7x")]
    assert simulated.groupby("participant_id").size().tolist() == [6, 6, 6]
    assert all(p.completed_at is not None for p in people)
    assert np.isin(simulated[simulated.item == "lively"].value_number, [1, 2, 3, 4, 5]).all()


ITEM_FIELDS = ["age", "age:prefer-not", "gender", "gender:detail", "pets:1", "pets:2", "pets:3", "idempotency_key"]
VALUES = ["34", "on", "Woman", "Prefer to self-describe", "prefer-not-to-say", "b" * 70_000, "fresh-key-0123456789"]


@pytest.fixture(scope="module")
def on_a_page(app: Flask) -> Iterator[Visitor]:
    """A participant kept on the first questionnaire page: the fuzzed posts never answer `robots`, a required
    item, so every one of them must be refused."""
    http = httpx.Client(transport=httpx.WSGITransport(app=app), base_url="http://testserver")
    me = Visitor(http, retry_for_s=0, app=app)
    assert me.consent_and_check_screen(PROLIFIC_PID="q-fuzz", STUDY_ID="S").url.path == ABOUT_YOU
    yield me
    http.close()


@FUZZ
@given(
    fields=st.lists(st.tuples(st.sampled_from(ITEM_FIELDS) | nasty_text, st.sampled_from(VALUES) | nasty_text),
                    max_size=6),
    page=st.sampled_from([ABOUT_YOU, AFTER, "/questionnaire/before/nosuch", "/questionnaire/during/about_you"]),
)  # fmt: skip
def test_any_questionnaire_post_is_refused_without_a_change(
    app: Flask, on_a_page: Visitor, fields: list[tuple[str, str]], page: str
) -> None:
    content = raw_query([*fields, ("csrf_token", on_a_page.csrf)]).encode()
    response = check(app, lambda: post_raw(on_a_page, page, content, "application/x-www-form-urlencoded"))
    assert response.status_code in (303, 400, 404, 413)
    assert on_a_page.request("GET", "/").url.path == ABOUT_YOU


@FUZZ
@given(content=st.binary(max_size=300))
def test_a_binary_questionnaire_post_is_refused_without_a_change(
    app: Flask, on_a_page: Visitor, content: bytes
) -> None:
    signed = f"csrf_token={on_a_page.csrf}&idempotency_key=fresh-key-0123456789&".encode() + content
    response = check(app, lambda: post_raw(on_a_page, ABOUT_YOU, signed, "application/x-www-form-urlencoded"))
    assert response.status_code == 400


def test_responses_md_documents_exactly_the_questionnaire_columns() -> None:
    doc = (Path(__file__).resolve().parents[2] / "docs" / "responses.md").read_text()
    section = doc.split("## Questionnaires")[1].split("\n## ")[0]
    rows = [line.split("|")[1] for line in section.splitlines() if line.startswith("| `")]
    assert [name.strip("` ") for row in rows for name in row.split(",")] == list(QUESTIONNAIRE_COLUMNS)
