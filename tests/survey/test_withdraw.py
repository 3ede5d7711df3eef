"""Withdrawal: `spinestudy survey withdraw ID` and the admin's form delete a participant's answers, reasons and
events, keep an audit line with nothing about who, and the exports leave them out."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner
from flask import Flask
from sqlalchemy import select

from spinestudy.cli import cli
from survey_app import store
from survey_app.context import services
from survey_app.export import responses_frame
from survey_app.models import Assignment, Event, Participant, TrialResponse, Withdrawal
from tests.survey.conftest import Visitor, logged_in_admin


def answered(visitor, pid: str, reason: str) -> None:
    me: Visitor = visitor()
    me.start(pid)
    for _ in range(2):
        assert me.answer(reason=reason).status_code == 200


def left_of(app: Flask, pid: str) -> dict[str, int]:
    """What the database still holds of one participant, table by table."""
    with services(app).read_sessions() as session:
        ids = list(session.scalars(select(Participant.id).where(Participant.participant_key == pid)))
        assignments = list(session.scalars(select(Assignment.id).where(Assignment.participant_id.in_(ids))))
        return {
            "participant": len(ids),
            "assignment": len(assignments),
            "trial_response": len(
                list(session.scalars(select(TrialResponse.id).where(TrialResponse.participant_id.in_(ids))))
            ),
            "event": len(list(session.scalars(select(Event.id).where(Event.assignment_id.in_(assignments))))),
        }


def audit(app: Flask) -> list[tuple[str, int]]:
    with services(app).read_sessions() as session:
        return [(row.via, row.answers_deleted) for row in session.scalars(select(Withdrawal).order_by(Withdrawal.id))]


def test_the_command_deletes_answers_reasons_and_events_and_keeps_an_anonymous_audit_line(
    app: Flask, visitor, db_url: str, stimuli: Path
) -> None:
    answered(visitor, "withdraws-cli", "my very own reason")
    answered(visitor, "stays", "another reason")
    before = left_of(app, "withdraws-cli")
    assert before["trial_response"] == 3 and before["event"] > 0  # the practice and two trials
    done = CliRunner().invoke(
        cli, ["survey", "withdraw", "withdraws-cli", "--db", db_url, "--study", str(stimuli / "study.toml")]
    )
    assert done.exit_code == 0, done.output
    assert done.output == "withdrew withdraws-cli: 3 answer(s) and their events deleted (1 withdrawn so far)\n"
    assert left_of(app, "withdraws-cli") == {"participant": 0, "assignment": 0, "trial_response": 0, "event": 0}
    assert left_of(app, "stays")["trial_response"] == 3
    assert audit(app) == [("cli", 3)]  # when and how, nothing about who
    with services(app).read_sessions() as session:
        frame = responses_frame(session, "survey-test", services(app).study.exclusion)
    assert "withdraws-cli" not in set(frame["participant_id"]) and "stays" in set(frame["participant_id"])
    assert "my very own reason" not in set(frame["reason"]) and frame.attrs["withdrawn"] == 1


def test_withdrawing_an_unknown_id_says_so_and_deletes_nothing(app: Flask, db_url: str, stimuli: Path) -> None:
    before = audit(app)
    done = CliRunner().invoke(
        cli, ["survey", "withdraw", "nobody-here", "--db", db_url, "--study", str(stimuli / "study.toml")]
    )
    assert done.exit_code == 1
    assert done.output == "Error: no participant 'nobody-here' in this study (nothing deleted)\n"
    assert audit(app) == before


@pytest.fixture
def admin(app: Flask, visitor) -> Visitor:
    return logged_in_admin(app, visitor)


def test_the_admin_withdraws_a_participant_after_typing_the_id_twice(app: Flask, visitor, admin: Visitor) -> None:
    answered(visitor, "withdraws-admin", "a reason")
    wrong = admin.post_form("/admin/participants/withdraw", {"participant_id": "withdraws-admin", "confirm": "x"})
    assert wrong.status_code == 400 and "type the participant id again" in wrong.text
    assert left_of(app, "withdraws-admin")["trial_response"] == 3
    unknown = admin.post_form("/admin/participants/withdraw", {"participant_id": "ghost", "confirm": "ghost"})
    assert unknown.status_code == 404 and "no participant &#39;ghost&#39;" in unknown.text
    page = admin.post_form(
        "/admin/participants/withdraw", {"participant_id": "withdraws-admin", "confirm": "withdraws-admin"}
    )
    assert page.url.path == "/admin/participants" and "withdrew withdraws-admin: 3 answer(s)" in page.text
    assert 'data-participant="withdraws-admin"' not in page.text
    assert left_of(app, "withdraws-admin") == {"participant": 0, "assignment": 0, "trial_response": 0, "event": 0}
    assert audit(app)[-1] == ("admin", 3)
    with services(app).read_sessions() as session:
        count = store.withdrawals(session, services(app).study_id)
    assert f'<td id="withdrawn">{count}</td>' in admin.request("GET", "/admin").text


def test_a_withdrawal_needs_an_admin_session(visitor) -> None:
    stranger: Visitor = visitor()
    stranger.request("GET", "/admin/login")
    page = stranger.post_form("/admin/participants/withdraw", {"participant_id": "stays", "confirm": "stays"})
    assert page.url.path == "/admin/login"


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_an_export_tells_the_analysis_how_many_withdrew(
    app: Flask, visitor, db_url: str, stimuli: Path, tmp_path: Path, suffix: str
) -> None:
    from analysis.responses import read_responses
    from contracts.responses import WITHDRAWN

    pid = f"withdraws-before-export-{suffix[1:]}"
    answered(visitor, pid, "gone")
    study = ["--db", db_url, "--study", str(stimuli / "study.toml")]
    assert CliRunner().invoke(cli, ["survey", "withdraw", pid, *study]).exit_code == 0
    with services(app).read_sessions() as session:
        withdrawn = store.withdrawals(session, services(app).study_id)
    out = tmp_path / f"responses{suffix}"
    done = CliRunner().invoke(cli, ["survey", "export", *study, "--out", str(out)])
    assert done.exit_code == 0 and f"({withdrawn} withdrawn, not included)" in done.output
    frame = read_responses(out)  # what `spinestudy analyse --responses` reads; its report states the count
    assert frame.attrs[WITHDRAWN] == withdrawn and pid not in set(frame["participant_id"])
