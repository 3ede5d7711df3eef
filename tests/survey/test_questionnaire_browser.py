"""One participant in Debian's headless Chromium answers every questionnaire block, before and after the trials,
on a desktop window: the pages show their items, refuse a missing answer beside its item, and the study completes.

With SPINESTUDY_SCREENSHOT_DOCS set, the 1366 x 768 view of the questionnaire page after the trials is
docs/survey-questionnaire.png; without it the screenshots go to test-artifacts/ only.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from flask import Flask
from playwright.sync_api import Browser, Page, expect, sync_playwright

from survey_app.config import SurveyConfig
from tests.survey.conftest import REPO, serving
from tests.survey.questionnaire_study import write_study
from tests.survey.test_browser import ARTIFACTS, CHROMIUM, CHROMIUM_ARGS, finish

pytestmark = [pytest.mark.browser, pytest.mark.slow]

DOC_SCREENSHOT = REPO / "docs" / "survey-questionnaire.png"
SCREENSHOT_DOCS_ENV = "SPINESTUDY_SCREENSHOT_DOCS"


@pytest.fixture(scope="module")
def survey_config(stimuli: Path, tmp_path_factory: pytest.TempPathFactory) -> SurveyConfig:
    folder = tmp_path_factory.mktemp("questionnaire-browser")
    return SurveyConfig(f"sqlite:///{folder / 'survey.db'}", stimuli, write_study(folder))


@pytest.fixture(scope="module")
def url(app: Flask) -> Iterator[str]:
    with serving(app) as running:
        yield running


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield launched
        launched.close()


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
    expect(page.locator("#code")).to_have_text("TEST-DONE-42")
    page.close()
