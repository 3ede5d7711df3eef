"""One participant in Debian's headless Chromium answers every questionnaire block, before and after the trials
and per strategy, on a desktop window: the pages show their items, refuse a missing answer beside its item, lock
a robot's ratings until the server believed its clip ended, and the study completes.

With SPINESTUDY_SCREENSHOT_DOCS set, the 1366 x 768 views of a Godspeed page and of the questionnaire page
after the trials are docs/survey-godspeed.png and docs/survey-questionnaire.png; without it the screenshots go
to test-artifacts/ only.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from flask import Flask
from playwright.sync_api import Browser, Page, expect

from survey_app.config import SurveyConfig
from tests.shared import build_once
from tests.survey.conftest import REPO, serving
from tests.survey.questionnaire_study import build_solo_stimuli, write_godspeed_study
from tests.survey.test_browser import ARTIFACTS, browser, finish

__all__ = ["browser"]  # the module's Chromium, as test_browser launches it

pytestmark = [pytest.mark.browser, pytest.mark.slow]

DOC_SCREENSHOT = REPO / "docs" / "survey-questionnaire.png"
GODSPEED_SCREENSHOT = REPO / "docs" / "survey-godspeed.png"
SCREENSHOT_DOCS_ENV = "SPINESTUDY_SCREENSHOT_DOCS"


@pytest.fixture(scope="module")
def survey_config(tmp_path_factory: pytest.TempPathFactory) -> SurveyConfig:
    stimuli = build_once(tmp_path_factory, "survey-stimuli-solo", build_solo_stimuli)
    folder = tmp_path_factory.mktemp("questionnaire-browser")
    return SurveyConfig(f"sqlite:///{folder / 'survey.db'}", stimuli, write_godspeed_study(folder, every_block=True))


@pytest.fixture(scope="module")
def url(app: Flask) -> Iterator[str]:
    with serving(app) as running:
        yield running


def next_page(page: Page) -> None:
    page.click("#questionnaire-next")
    page.wait_for_load_state()


def test_a_participant_answers_every_block_in_chromium(url: str, browser: Browser) -> None:
    ARTIFACTS.mkdir(exist_ok=True)
    page = browser.new_page(viewport={"width": 1366, "height": 768})
    page.goto(f"{url}/?PROLIFIC_PID=chromium-q&STUDY_ID=S&SESSION_ID=X")
    page.click("#accept")
    page.wait_for_url("**/questionnaire/before/about_you")
    expect(page.locator("h1")).to_have_text("About you")
    page.fill("#item-age input[type=number]", "34")
    page.check("#item-gender input[value='Prefer to self-describe']")
    page.fill("#item-gender input[type=text]", "in my own words")
    page.check("#item-pets input[name='pets:1']")
    page.check("#item-pets input[name='pets:2']")
    next_page(page)  # robots unanswered: refused beside its item, the rest kept
    expect(page.locator("#error-robots")).to_have_text("please answer this question")
    expect(page.locator("#item-age input[type=number]")).to_have_value("34")
    assert page.locator("#item-pets input[name='pets:2']").is_checked()
    page.check("#item-robots input[value='4']")
    next_page(page)
    page.wait_for_url("**/instructions")
    page.click("#start-practice")
    finish(page, 4)  # the practice and the three trials
    for left in range(4, 0, -1):  # each strategy's robot alone, then its Godspeed items
        page.wait_for_url("**/questionnaire/after/godspeed")
        expect(page.locator("#rated-left")).to_contain_text(f"{left} robot")
        first = page.locator("#item-animacy_dead_alive input[value='4']")
        assert first.is_disabled()  # inside the items' fieldset, locked until the server believed `ended`
        page.click("#play")
        expect(first).to_be_enabled(timeout=15_000)
        page.check("#item-animacy_dead_alive input[value='4']")
        page.check("#item-likeability_dislike_like input[value='5']")
        if left == 4:
            page.screenshot(path=str(ARTIFACTS / "survey-godspeed.png"))
            if os.environ.get(SCREENSHOT_DOCS_ENV):
                page.screenshot(path=str(GODSPEED_SCREENSHOT))
        old = page.get_attribute("#rated", "data-clip-id")
        page.click("#questionnaire-next")
        page.wait_for_function(
            f"() => !document.getElementById('rated') || document.getElementById('rated').dataset.clipId !== {old!r}"
        )
    page.wait_for_url("**/questionnaire/after/after_trials")
    expect(page.locator("#item-lively .pole")).to_have_text(["Dead", "Alive"])
    page.check("#item-lively input[value='5']")
    page.fill("#item-comment textarea", "<b>fine</b>")
    page.screenshot(path=str(ARTIFACTS / "survey-questionnaire.png"))
    if os.environ.get(SCREENSHOT_DOCS_ENV):
        page.screenshot(path=str(DOC_SCREENSHOT))
    box = page.locator("#questionnaire-next").bounding_box()
    assert box is not None and box["y"] + box["height"] <= 768  # the whole page without scrolling
    next_page(page)
    page.wait_for_url("**/questionnaire/after/closing")
    next_page(page)
    expect(page.locator("#code")).to_have_text("TEST-DONE-42")
    page.close()
