"""The researcher's preview link: the whole study as a pilot run, left out of exports and figures by default."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
from click.testing import CliRunner
from flask import Flask

from spinestudy.cli import cli
from survey_app.context import services
from survey_app.export import responses_frame
from survey_app.models import Participant
from tests.survey.conftest import Visitor, logged_in_admin


def preview_link(app: Flask, visitor) -> str:
    admin = logged_in_admin(app, visitor)
    found = re.search(
        r'id="preview-link" href="http://testserver(/\?preview=[0-9a-f]{32})"', admin.request("GET", "/admin").text
    )
    assert found is not None
    return found.group(1)


def test_the_preview_link_runs_the_whole_study_as_a_pilot_left_out_by_default(
    app: Flask, visitor, db_url: str, stimuli: Path, tmp_path: Path
) -> None:
    link = preview_link(app, visitor)
    researcher: Visitor = visitor()
    assert researcher.request("GET", link).url.path == "/screen"
    researcher.screen()
    assert researcher.post_form("/consent", {"consent": "accept"}).url.path == "/instructions"
    researcher.request("GET", "/start-practice")
    while researcher.request("GET", "/trial").url.path == "/trial":
        assert researcher.answer().status_code == 200
    assert researcher.request("GET", "/complete").status_code == 200
    with services(app).read_sessions() as session:
        (pilot,) = session.query(Participant).filter_by(platform="pilot").all()
        assert pilot.is_pilot and pilot.completed_at is not None and pilot.participant_key.startswith("pilot-")
        rules = services(app).study.exclusion
        assert pilot.participant_key not in set(responses_frame(session, "survey-test", rules)["participant_id"])
        included = responses_frame(session, "survey-test", rules, pilots=True)
    assert (included["platform"] == "pilot").sum() == 3  # the three counted trials
    out = tmp_path / "with-pilots.csv"
    study = str(stimuli / "study.toml")
    done = CliRunner().invoke(
        cli, ["survey", "export", "--db", db_url, "--study", study, "--out", str(out), "--pilots"]
    )
    assert done.exit_code == 0, done.output
    assert pilot.participant_key in set(pd.read_csv(out)["participant_id"])
    CliRunner().invoke(cli, ["survey", "export", "--db", db_url, "--study", study, "--out", str(out)])
    assert pilot.participant_key not in set(pd.read_csv(out)["participant_id"])


def test_a_preview_link_with_the_wrong_token_is_refused_and_stores_nothing(app: Flask, visitor) -> None:
    me: Visitor = visitor()
    page = me.enter(preview="0" * 32)
    assert page.status_code == 403 and "the admin dashboard shows the current one" in page.text
    assert me.request("GET", "/consent").url.path != "/consent"
