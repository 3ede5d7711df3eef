"""The trial page fits common screens: at 1280 x 720, 1366 x 768 and 1920 x 1080 the video (at its native size),
the three questions and Next are all in the window without scrolling, in Debian's Chromium; on the smallest
screen the check lets through the video is never shrunk; keyboard focus follows Play into the questions.

The clips here have the real study's size (three 256 x 480 panels: 768 x 480). With
SPINESTUDY_SCREENSHOT_CLIP set to a real triad clip, the 1366 x 768 view is docs/survey-trial.png.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Browser, Page, expect

from spinestudy.study import load_study
from survey_app import credentials
from survey_app.config import SurveyConfig
from survey_app.db import make_engine, session_factory
from tests.survey.conftest import SCREENSHOT_CLIP_ENV, STUDY_TOML, Server, build_stimuli
from tests.survey.test_browser import (
    ARTIFACTS,
    DOC_SCREENSHOT,
    answer,
    answer_check,
    browser,
    submit_and_wait,
    watch_to_end,
)

__all__ = ["browser"]  # the module's Chromium, shared with test_browser

pytestmark = [pytest.mark.browser, pytest.mark.slow]

ADMIN_PASSWORD = "correct horse battery"
SHIPPED = load_study(Path(__file__).resolve().parents[2] / "data" / "study.toml")
REAL_PANEL = (SHIPPED.render.panel_width, SHIPPED.render.height)  # one robot of the shipped study's triads
# the smallest window the screen check lets through: the study's floor, or the whole triad if larger
SMALLEST = (
    max(SHIPPED.survey.min_screen_width_px, 3 * REAL_PANEL[0]),
    max(SHIPPED.survey.min_screen_height_px, REAL_PANEL[1]),
)
ON_SCREEN = ["#clip", "#q-most_natural", "#q-least_natural", "#q-interact", "#reason", "#submit", "#play"]
# an instructed attention check first: its instruction is the most a trial page shows
LAYOUT_STUDY = STUDY_TOML.replace("count = 0  # test_watching", 'count = 1\npositions = [0]\nkind = "instructed"  #')


@pytest.fixture(scope="module")
def survey(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    root = build_stimuli(tmp_path_factory.mktemp("real-size"), REAL_PANEL)
    (root / "study.toml").write_text(LAYOUT_STUDY)
    running = Server(SurveyConfig(f"sqlite:///{root / 'survey.db'}", root, root / "study.toml"), workers=2)
    running.start()
    engine = make_engine(running.config.database_url)
    with session_factory(engine)() as session:
        credentials.set_admin_password(session, ADMIN_PASSWORD)
    engine.dispose()
    yield running.url
    running.stop()


def open_trial(browser: Browser, survey: str, width: int, height: int, pid: str) -> Page:
    page = browser.new_context(viewport={"width": width, "height": height}).new_page()
    page.goto(f"{survey}/?PROLIFIC_PID={pid}&STUDY_ID=S&SESSION_ID=X")
    page.click("#accept")
    page.click("#start-practice")
    return page


def assert_fits(page: Page, width: int, height: int) -> None:
    """Every control is inside the window, nothing scrolls, and the video is shown at its native size."""
    boxes = page.evaluate(
        """selectors => selectors.map(s => {
            const r = document.querySelector(s).getBoundingClientRect();
            return [s, r.left, r.top, r.right, r.bottom];
        })""",
        ON_SCREEN,
    )
    for selector, left, top, right, bottom in boxes:
        assert left >= 0 and top >= 0 and right <= width and bottom <= height, (selector, right, bottom)
    scroll = page.evaluate("() => [document.documentElement.scrollWidth, document.documentElement.scrollHeight]")
    assert scroll == [width, height]
    assert_native(page)


def assert_native(page: Page) -> None:
    page.wait_for_function("() => document.getElementById('clip').videoWidth > 0")  # the clip's own size is known
    shown = page.evaluate(
        "() => { const v = document.getElementById('clip'); return [v.clientWidth, v.clientHeight, v.videoWidth, "
        "v.videoHeight]; }"
    )
    assert shown[:2] == shown[2:], shown


@pytest.mark.parametrize(("width", "height"), [(1280, 720), (1366, 768), (1920, 1080)])
def test_the_trial_fits_the_window_without_scrolling(survey: str, browser: Browser, width: int, height: int) -> None:
    page = open_trial(browser, survey, width, height, f"layout-{width}")
    expect(page.locator("#progress")).to_have_text("Practice video (not counted)")
    assert_fits(page, width, height)
    page.focus("#play")
    page.keyboard.press("Enter")  # Play from the keyboard: focus moves into the questions, not out of the form
    page.wait_for_function("() => document.activeElement.id === 'q-most_natural'")
    expect(page.locator("#submit")).to_be_enabled(timeout=30_000)
    page.wait_for_function(
        "() => document.activeElement.name === 'most_natural' && document.activeElement.value === 'L'"
    )
    answer(page, "L", "R", "L")
    submit_and_wait(page)
    expect(page.locator("#instruction")).to_be_visible()  # the attention check: the fullest trial page
    assert_fits(page, width, height)
    if (width, height) == (1366, 768):
        watch_to_end(page)
        answer_check(page)
        submit_and_wait(page)
        assert_fits(page, width, height)  # a trial without an instruction
        watch_to_end(page)
        answer(page, "R", "L", "R", reason="The right one's back moves like a dog's.")
        ARTIFACTS.mkdir(exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "survey-trial.png"))  # the window as the participant sees it
        if os.environ.get(SCREENSHOT_CLIP_ENV):  # a real triad in every clip: the picture for docs/survey.md
            shutil.copy(ARTIFACTS / "survey-trial.png", DOC_SCREENSHOT)
    page.context.close()


def test_on_the_smallest_screen_the_check_passes_the_video_keeps_its_size(survey: str, browser: Browser) -> None:
    page = open_trial(browser, survey, *SMALLEST, "layout-smallest")
    assert_native(page)
    page.context.close()


def test_the_admin_buttons_do_not_overlap_on_a_phone(survey: str, browser: Browser) -> None:
    page = browser.new_context(viewport={"width": 390, "height": 844}).new_page()
    page.goto(f"{survey}/admin/login")
    page.fill("input[name=password]", ADMIN_PASSWORD)
    page.press("input[name=password]", "Enter")
    page.wait_for_url("**/admin")
    boxes = page.eval_on_selector_all(
        "form.actions > *:not([type=hidden])",
        "els => els.map(e => { const r = e.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; })",
    )
    assert len(boxes) == 4  # log out and three links
    for i, (left, top, right, bottom) in enumerate(boxes):
        assert right <= 390, boxes
        for other in boxes[i + 1 :]:
            apart = right <= other[0] or other[2] <= left or bottom <= other[1] or other[3] <= top
            assert apart, (boxes[i], other)
    page.context.close()
