"""The trial as data (`/trial.json`), and the one choice model the survey's simulated participants share with the
offline export."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from flask import Flask

from analysis.participants import simulate_responses
from contracts.manifest import load_manifest
from contracts.preferences import Preferences
from survey_app.app import create_app
from survey_app.config import SurveyConfig
from survey_app.context import services
from survey_app.export import responses_frame
from survey_app.simulate import simulate_http
from tests.survey.conftest import BASELINE, STRATEGIES, Visitor, participant_page_data, serving

ANSWER = ("most_natural", "least_natural", "interact")


def test_the_trial_as_data_is_what_the_trial_page_shows(visitor: Callable[..., Visitor]) -> None:
    me = visitor()
    me.consent_and_check_screen(PROLIFIC_PID="json1", STUDY_ID="S", SESSION_ID="X")
    assert me.request("GET", "/trial.json").url.path == "/instructions"  # not on a trial yet: where it belongs
    me.request("GET", "/start-practice")
    page = me.request("GET", "/trial")
    shown = participant_page_data(page.text)
    data = me.request("GET", "/trial.json")
    assert data.headers["content-type"] == "application/json" and data.headers["Cache-Control"] == "no-store"
    trial = data.json()
    assert (trial["clip_id"], trial["trial_index"], trial["check"]) == (shown["clip-id"], -1, None)
    assert [(p["panel"], p["label"]) for p in trial["panels"]] == [("L", "Left"), ("M", "Middle"), ("R", "Right")]
    assert [s["type"] for s in trial["sources"]] == ["video/webm", "video/mp4"]
    assert all(f'<source src="{s["url"]}"' in page.text for s in trial["sources"])
    form = trial["form"]
    assert form["answer_url"] == "/api/answer" and form["fields"] == [
        *ANSWER,
        "reason",
        "idempotency_key",
        "confirm_same",
    ]
    assert form["idempotency_key"] != shown["key"]  # a fresh key per load, as the page's
    assert me.request("GET", trial["sources"][0]["url"]).status_code == 200
    me.csrf = form["csrf_token"]  # the JSON's token is this session's
    me.watch(trial["clip_id"])
    body = {"clip_id": trial["clip_id"], "idempotency_key": form["idempotency_key"], "reason": ""}
    answered = me.post_json(form["answer_url"], {**body, "most_natural": "L", "least_natural": "R", "interact": "L"})
    assert answered.status_code == 200 and answered.json()["next"] == "/trial"
    assert me.request("GET", "/trial.json").json()["trial_index"] == 0


def test_a_malformed_trial_json_request_is_refused(visitor: Callable[..., Visitor]) -> None:
    me = visitor()
    me.consent_and_check_screen(PROLIFIC_PID="json2", STUDY_ID="S", SESSION_ID="X")
    me.request("GET", "/start-practice")
    refused = me.request("GET", "/trial.json", params={"clip": "other"})
    assert refused.status_code == 400 and "Traceback" not in refused.text
    assert me.request("POST", "/trial.json").status_code == 405
    stranger = visitor()  # no study session: sent to the entry page, no trial shown
    assert stranger.request("GET", "/trial.json").url.path != "/trial.json"


@pytest.mark.slow
def test_the_http_client_and_the_offline_export_choose_alike_for_one_seed(stimuli: Path, tmp_path: Path) -> None:
    prefs = Preferences(
        utilities={"*": dict.fromkeys((BASELINE, *STRATEGIES), 0.0) | {"foot": 0.8, "stiffness": -0.6}},
        reason_share=0.5,
        careless_share=0.3,
    )
    manifest = load_manifest(stimuli)
    config = SurveyConfig(f"sqlite:///{tmp_path / 'sim.db'}", stimuli, stimuli / "study.toml")
    app: Flask = create_app(config)
    try:
        with serving(app) as url:
            outcomes = simulate_http(url, manifest, prefs, 4, seed=11, concurrency=1)
        assert all(o.completed and not o.errors for o in outcomes), [o.problems for o in outcomes]
        with services(app).read_sessions() as session:
            online = responses_frame(session, services(app).study.name, services(app).study.exclusion)
    finally:
        services(app).engine.dispose()
    offline, _ = simulate_responses(manifest, prefs, 4, np.random.default_rng(11))
    columns = ["clip_id", "most_natural_panel", "least_natural_panel", "interact_panel", "reason"]
    for i in range(4):
        mine = online[online["participant_id"] == f"sim11x{i:06d}"][columns].sort_values("clip_id", ignore_index=True)
        theirs = offline[offline["participant_id"] == f"sim-{i:06d}"][columns].sort_values("clip_id", ignore_index=True)
        assert len(mine) == len(manifest.clips_for_variant(i % manifest.variants))
        assert mine.astype(str).equals(theirs.astype(str)), (i, mine, theirs)
    assert online["reason"].ne("").any()  # the reasons too are one draw
