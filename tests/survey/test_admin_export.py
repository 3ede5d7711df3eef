"""Admin login, the live dashboard, and the export's exact columns (SQLite and PostgreSQL)."""

from __future__ import annotations

import io
import re
from pathlib import Path

import pandas as pd
import pytest
from flask import Flask

from contracts.responses import EXPORT_COLUMNS
from spinestudy.study import ExclusionRules
from survey_app import credentials, store
from survey_app.context import services
from survey_app.export import participant_exclusions
from tests.survey.conftest import STRATEGIES, Visitor

PASSWORD = "correct horse battery"
RESPONSES_DOC = Path(__file__).resolve().parents[2] / "docs" / "responses.md"


@pytest.fixture(scope="module")
def populated(app: Flask, visitor_factory) -> Flask:
    with services(app).sessions() as session:
        credentials.set_admin_password(session, PASSWORD)
    good = visitor_factory()
    good.start("exp-good")
    for most, least in [("L", "R"), ("M", "L"), ("R", "M")]:
        assert good.answer(most=most, least=least, interact=most, reason="<b>bold</b> & more").status_code == 200
    liner = visitor_factory()
    liner.start("exp-liner")
    for _ in range(3):
        assert liner.answer(most="L", least="L", interact="L", confirm_same=True).status_code == 200
    partial = visitor_factory()
    partial.start("exp-partial")
    assert partial.answer().status_code == 200
    return app


@pytest.fixture(scope="module")
def visitor_factory(app: Flask):
    import httpx

    def make(remote_addr: str = "127.0.0.1") -> Visitor:
        http = httpx.Client(
            transport=httpx.WSGITransport(app=app, remote_addr=remote_addr), base_url="http://testserver"
        )
        return Visitor(http, retry_for_s=0, app=app)

    return make


def admin(visitor_factory, password: str = PASSWORD, addr: str = "127.0.0.1") -> tuple[Visitor, object]:
    me = visitor_factory(addr)
    me.request("GET", "/admin/login")
    return me, me.post_form("/admin/login", {"password": password})


def test_admin_needs_the_password(populated, visitor_factory) -> None:
    assert visitor_factory().request("GET", "/admin").url.path == "/admin/login"
    _, wrong = admin(visitor_factory, "guess", addr="10.0.0.1")
    assert wrong.status_code == 401
    _, right = admin(visitor_factory)
    assert right.url.path == "/admin" and "exp-good" not in right.text


def test_login_is_rate_limited(populated, visitor_factory) -> None:
    for _ in range(5):
        assert admin(visitor_factory, "nope", addr="10.9.9.9")[1].status_code == 401
    _, blocked = admin(visitor_factory, PASSWORD, addr="10.9.9.9")  # even the right password waits
    assert blocked.status_code == 429
    assert admin(visitor_factory, PASSWORD, addr="10.9.9.8")[1].status_code == 200


def table(html: str, table_id: str) -> dict[str, str]:
    body = html.split(f'<table id="{table_id}">')[1].split("</table>")[0]
    return dict(re.findall(r"<tr><th>([^<]+)</th><td>([^<]+)</td></tr>", body))


def test_dashboard_shows_live_counts_and_exclusions(populated, visitor_factory) -> None:
    _, page = admin(visitor_factory)
    people = table(page.text, "participants")
    assert (people["completed"], people["excluded"], people["used in analysis (completed, not excluded)"]) == (
        "2",
        "1",
        "1",
    )
    assert table(page.text, "exclusions") == {"same-most-least": "1", "position-lining": "1"}
    assert sum(int(n) for n in table(page.text, "clips").values()) == 7  # 3 + 3 + 1 counted answers
    assert sum(int(n) for n in table(page.text, "variants").values()) == 3
    assert people["median completion time"].endswith(" s")


def export_frame(me: Visitor, fmt: str) -> pd.DataFrame:
    response = me.request("GET", f"/admin/export.{fmt}")
    assert response.status_code == 200
    reader = pd.read_csv if fmt == "csv" else pd.read_parquet
    return (
        reader(io.BytesIO(response.content), keep_default_na=False)
        if fmt == "csv"
        else reader(io.BytesIO(response.content))
    )


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_export_has_exactly_the_documented_columns(populated, visitor_factory, fmt: str) -> None:
    me, _ = admin(visitor_factory)
    frame = export_frame(me, fmt)
    responses_doc = RESPONSES_DOC.read_text().split("## Questionnaires")[0]  # the questionnaires' table follows
    table_rows = [line.split("|")[1] for line in responses_doc.splitlines() if line.startswith("| `")]
    documented = [name.strip("` ") for row in table_rows for name in row.split(",")]
    assert list(frame.columns) == list(EXPORT_COLUMNS) == documented
    good = frame[frame.participant_id == "exp-good"].sort_values("trial_index")
    assert list(good.trial_index) == [0, 1, 2]  # practice is not exported
    assert list(good.most_natural_panel) == ["L", "M", "R"]
    for _, row in good.iterrows():
        assert row.most_natural_strategy == row.panels.split("|")["LMR".index(row.most_natural_panel)]
        assert set(row.panels.split("|")) <= {*STRATEGIES, "fixed"}
    assert set(good.reason) == {"<b>bold</b> & more"}  # stored as typed; escaped only on display
    assert not good.excluded.astype(bool).any() and good.completed.astype(bool).all()
    liner = frame[frame.participant_id == "exp-liner"]
    assert set(liner.exclusion_reason) == {"same-most-least;position-lining"}
    assert liner.excluded.astype(bool).all() and liner.completed.astype(bool).all()
    partial = frame[frame.participant_id == "exp-partial"]
    assert len(partial) == 1 and not partial.completed.astype(bool).any()
    assert (frame.answer_latency_s >= 0).all() and frame.watched_to_end.astype(bool).all()
    assert all(str(t).endswith("Z") for t in frame.answered_at)


def test_instant_answers_are_speeders_under_the_default_rules(populated) -> None:
    with services(populated).sessions() as session:
        reasons = participant_exclusions(session, ExclusionRules())
        keys = {p.id: p.participant_key for p in store.participants(session)}
    by_key = {keys[pid]: r for pid, r in reasons.items()}
    assert "speeder" in by_key["exp-good"] and "speeder" in by_key["exp-partial"]


def test_the_admin_progress_counts_videos_as_the_participant_sees_them(populated, visitor_factory) -> None:
    me, _ = admin(visitor_factory)
    page = me.request("GET", "/admin/participants").text
    row = page[page.index('data-participant="exp-partial"') :]
    # one counted trial answered: the participant's page says "Video 2 of 3", the admin 1 of 3 answered
    assert '<td class="progress">1/3</td>' in row[: row.index("</tr>")]
