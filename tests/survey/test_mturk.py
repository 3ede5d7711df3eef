"""MTurk's ExternalQuestion: the preview, the submit host check, the iframe, and a worker submitting the HIT.

The browser test runs the survey in-process with one extra submit host, a
local stand-in for MTurk's `/mturk/externalSubmit` that records what it was
posted; that host is allowed only through `SurveyConfig.mturk_submit_hosts`,
which the environment cannot set.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, HTTPServer
from pathlib import Path
from typing import ClassVar
from urllib.parse import parse_qs, urlencode

import pytest
from flask import Flask
from playwright.sync_api import Browser, expect
from sqlalchemy import func, select

from survey_app.app import create_app
from survey_app.config import MTURK_SUBMIT_HOSTS, SurveyConfig
from survey_app.context import services
from survey_app.models import Participant
from tests.survey.conftest import serving
from tests.survey.test_browser import browser, finish

__all__ = ["browser"]  # the module's Chromium, shared with test_browser

HIT = {"workerId": "WORKER1", "assignmentId": "ASSIGN1", "hitId": "HIT1"}


def participants(app: Flask) -> int:
    with services(app).read_sessions() as session:
        return session.scalar(select(func.count()).select_from(Participant)) or 0


def test_the_preview_shows_the_task_and_a_sample_clip_and_stores_nothing(app, visitor, stimuli) -> None:
    before = participants(app)
    me = visitor()
    page = me.enter(assignmentId="ASSIGNMENT_ID_NOT_AVAILABLE", hitId="HIT1", turkSubmitTo="https://www.mturk.com")
    assert page.status_code == 200 and "Test consent: you will watch short robot videos." in page.text
    assert 'src="/sample.webm"' in page.text and 'src="/sample.mp4"' in page.text
    assert (
        "frame-ancestors https://worker.mturk.com https://workersandbox.mturk.com"
        in page.headers["content-security-policy"]
        and "x-frame-options" not in page.headers
    )
    clip = me.request("GET", "/sample.webm")
    assert clip.status_code == 200 and clip.content == (stimuli / "clips" / "practice.webm").read_bytes()
    assert participants(app) == before
    assert me.request("GET", "/sample.ogg").status_code == 400


@pytest.mark.parametrize(
    "submit_to",
    [
        "https://evil.example.org",
        "http://www.mturk.com",  # not HTTPS
        "https://www.mturk.com.evil.example.org",
        "https://www.mturk.com/mturk/elsewhere",
        "javascript:alert(1)",
    ],
)
def test_a_submit_host_that_is_not_mturks_is_refused(app, visitor, submit_to: str) -> None:
    before = participants(app)
    page = visitor().enter(**HIT, turkSubmitTo=submit_to)
    assert page.status_code == 400
    hosts = "https://www.mturk.com, https://workersandbox.mturk.com"
    assert f"turkSubmitTo must be one of MTurk&#39;s ({hosts})" in page.text
    assert participants(app) == before


@pytest.mark.parametrize("submit_to", ["https://www.mturk.com/", "https://workersandbox.mturk.com"])
def test_every_ending_posts_the_assignment_to_the_host_mturk_sent(app, visitor, submit_to: str) -> None:
    worker = f"W{len(submit_to)}"
    me = visitor()
    me.enter(workerId=worker, assignmentId=f"A-{worker}", hitId="HIT1", turkSubmitTo=submit_to)
    me.screen()
    ending = me.post_form("/consent", {"consent": "decline"})
    origin = submit_to.rstrip("/")
    assert f'action="{origin}/mturk/externalSubmit"' in ending.text
    assert f'name="assignmentId" value="A-{worker}"' in ending.text and 'name="code" value="TEST-OUT-7"' in ending.text
    assert f"form-action 'self' {origin};" in ending.headers["content-security-policy"]
    assert "http-equiv" not in ending.text  # no redirect away from the submit button


def test_in_mturks_iframe_the_study_opens_in_its_own_tab(app, visitor) -> None:
    before = participants(app)
    framed = visitor().request(
        "GET", "/?" + urlencode({**HIT, "turkSubmitTo": MTURK_SUBMIT_HOSTS[1]}), headers={"Sec-Fetch-Dest": "iframe"}
    )
    assert 'id="open-study"' in framed.text and 'target="_blank"' in framed.text
    assert "workerId=WORKER1" in framed.text and participants(app) == before


class StandIn(BaseHTTPRequestHandler):
    """MTurk's externalSubmit endpoint, as far as a worker's browser sees it: it takes the form and thanks."""

    posts: ClassVar[list[tuple[str, dict[str, list[str]]]]] = []

    def do_POST(self) -> None:
        body = self.rfile.read(int(self.headers["Content-Length"])).decode()
        StandIn.posts.append((self.path, parse_qs(body)))
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.end_headers()
        self.wfile.write(b"<h1>HIT submitted</h1>")

    def log_message(self, format: str, *args: object) -> None:
        pass


@pytest.fixture
def mturk() -> Iterator[str]:
    server = HTTPServer(("127.0.0.1", 0), StandIn)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_port}"
    server.shutdown()
    server.server_close()


@pytest.fixture
def survey_with_stand_in(mturk: str, stimuli: Path, tmp_path: Path) -> Iterator[str]:
    config = SurveyConfig(
        f"sqlite:///{tmp_path / 'survey.db'}", stimuli, stimuli / "study.toml", mturk_submit_hosts=(mturk,)
    )
    app = create_app(config)
    with serving(app) as url:
        yield url
    services(app).engine.dispose()


@pytest.mark.browser
@pytest.mark.slow
# werkzeug's development server leaves a clip file open when the browser drops a preload mid-send
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_worker_completes_the_hit_and_submits_it_to_mturk(
    survey_with_stand_in: str, mturk: str, browser: Browser
) -> None:
    StandIn.posts.clear()
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.goto(f"{survey_with_stand_in}/?" + urlencode({**HIT, "turkSubmitTo": mturk}))
    page.click("#accept")
    page.wait_for_url("**/instructions")
    page.click("#start-practice")
    finish(page, 4)  # the practice and three trials
    expect(page.locator("#code")).to_have_text("TEST-DONE-42")
    page.click("#submit-hit")
    expect(page.locator("h1")).to_have_text("HIT submitted")
    assert StandIn.posts == [("/mturk/externalSubmit", {"assignmentId": ["ASSIGN1"], "code": ["TEST-DONE-42"]})]
    page.close()
