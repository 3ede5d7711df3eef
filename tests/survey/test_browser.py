"""One participant completes the study in Debian's headless Chromium, driven by Playwright.

The video must really play (currentTime advancing) and fire `ended` before the
answer controls unlock; a reload mid-study resumes the same trial.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Browser, Page, expect, sync_playwright

from survey_app.config import SurveyConfig
from tests.survey.conftest import REPO, Server

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--no-first-run", "--disable-quic",
]
ARTIFACTS = REPO / "test-artifacts"
DOC_SCREENSHOT = REPO / "docs" / "survey-trial.png"
ANSWER_CONTROLS = "#answer input, #answer textarea, #submit"


@pytest.fixture(scope="module")
def server(stimuli: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    config = SurveyConfig(f"sqlite:///{tmp_path_factory.mktemp('browser') / 'survey.db'}", stimuli, stimuli / "study.toml")
    running = Server(config, workers=2)
    running.start()
    yield running
    running.stop()


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield launched
        launched.close()


def controls_disabled(page: Page) -> list[bool]:
    return page.eval_on_selector_all(ANSWER_CONTROLS, "els => els.map(e => e.disabled)")


def try_to_skip_ahead(page: Page) -> None:
    """Seeking past what was watched is undone, and the answers stay locked."""
    page.click("#play")
    page.wait_for_function("() => document.getElementById('clip').currentTime > 0.2")
    page.evaluate("() => { const v = document.getElementById('clip'); v.currentTime = v.duration - 0.05; }")
    page.wait_for_timeout(300)
    position = page.evaluate("document.getElementById('clip').currentTime")
    duration = page.evaluate("document.getElementById('clip').duration")
    assert position < duration - 0.5, "seeking ahead was not undone"
    assert all(controls_disabled(page))
    page.evaluate("() => { const v = document.getElementById('clip'); v.pause(); v.currentTime = 0; }")


def watch_to_end(page: Page) -> None:
    """Play the clip; the controls stay locked while it plays and unlock only after `ended`."""
    page.evaluate("""() => {
        const v = document.getElementById('clip');
        window.__endedAt = null;
        v.addEventListener('ended', () => { window.__endedAt = v.currentTime; }, {once: true});
    }""")
    assert all(controls_disabled(page))
    page.click("#play")
    page.wait_for_function("() => document.getElementById('clip').currentTime > 0.3")
    early = page.evaluate("document.getElementById('clip').currentTime")
    assert all(controls_disabled(page))
    page.wait_for_function(f"() => document.getElementById('clip').currentTime > {early} + 0.3 || window.__endedAt !== null")
    later = page.evaluate("document.getElementById('clip').currentTime")
    assert later > early, "the video is not playing"
    expect(page.locator("#submit")).to_be_enabled(timeout=10_000)
    ended_at = page.evaluate("window.__endedAt")
    duration = page.evaluate("document.getElementById('clip').duration")
    assert ended_at is not None and ended_at == pytest.approx(duration, abs=0.1)
    assert not any(controls_disabled(page))


def answer(page: Page, most: str, least: str, interact: str, reason: str = "") -> None:
    for name, value in (("most_natural", most), ("least_natural", least), ("interact", interact)):
        page.check(f"input[name={name}][value={value}]")
    if reason:
        page.fill("#reason", reason)


def submit_and_wait(page: Page) -> None:
    old = page.get_attribute("#trial", "data-clip-id") if page.locator("#trial").count() else None
    page.click("#submit")
    page.wait_for_function(
        f"() => !document.getElementById('trial') || document.getElementById('trial').dataset.clipId !== {old!r}"
    )


def test_a_participant_completes_the_study_in_chromium(server: Server, browser: Browser) -> None:
    ARTIFACTS.mkdir(exist_ok=True)
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.goto(f"{server.url}/?PROLIFIC_PID=browser1&STUDY_ID=S&SESSION_ID=X")
    expect(page.locator("h1")).to_have_text("Information and consent")
    page.click("#accept")
    page.wait_for_url("**/instructions")
    page.click("#start-practice")
    expect(page.locator("#progress")).to_have_text("Practice video (not counted)")
    video = page.locator("#clip")
    assert video.evaluate("v => v.muted && v.hasAttribute('playsinline') && !v.controls")
    try_to_skip_ahead(page)
    watch_to_end(page)
    answer(page, "L", "R", "L")
    submit_and_wait(page)

    expect(page.locator("#progress")).to_have_text("Video 1 of 3")
    watch_to_end(page)
    answer(page, "M", "M", "M")  # most == least: the warn policy asks to confirm
    page.click("#submit")
    expect(page.locator("#warning")).to_contain_text("same robot as most and least natural")
    expect(page.locator("#submit")).to_have_text("Yes, submit anyway")
    submit_and_wait(page)

    expect(page.locator("#progress")).to_have_text("Video 2 of 3")
    clip_before = page.get_attribute("#trial", "data-clip-id")
    page.reload()
    expect(page.locator("#progress")).to_have_text("Video 2 of 3")
    assert page.get_attribute("#trial", "data-clip-id") == clip_before
    watch_to_end(page)
    answer(page, "R", "L", "R", reason="The right one's back <moves> like a dog's.")
    page.screenshot(path=str(ARTIFACTS / "survey-trial.png"))
    if not DOC_SCREENSHOT.exists():
        shutil.copy(ARTIFACTS / "survey-trial.png", DOC_SCREENSHOT)
    submit_and_wait(page)

    expect(page.locator("#progress")).to_have_text("Video 3 of 3")
    watch_to_end(page)
    answer(page, "L", "M", "L")
    submit_and_wait(page)

    expect(page.locator("#code")).to_have_text("TEST-DONE-42")
    page.screenshot(path=str(ARTIFACTS / "survey-complete.png"))
    page.close()


def test_a_small_window_is_refused(server: Server, browser: Browser) -> None:
    page = browser.new_page(viewport={"width": 700, "height": 900})
    page.goto(f"{server.url}/?PROLIFIC_PID=browser-small&STUDY_ID=S&SESSION_ID=X")
    page.click("#accept")
    expect(page.locator("#too-small")).to_contain_text("yours is 700 × 900")
    page.screenshot(path=str(ARTIFACTS / "survey-too-small.png"))
    page.close()


def start_practice(server: Server, browser: Browser, pid: str) -> tuple[object, Page]:
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    page = context.new_page()
    page.goto(f"{server.url}/?PROLIFIC_PID={pid}&STUDY_ID=S&SESSION_ID=X")
    page.click("#accept")
    page.wait_for_url("**/instructions")
    page.click("#start-practice")
    expect(page.locator("#progress")).to_have_text("Practice video (not counted)")
    return context, page


def test_the_page_stops_on_4xx_gives_up_after_repeated_5xx_and_rides_out_503(server: Server, browser: Browser) -> None:
    context, page = start_practice(server, browser, "browser-retry")
    watch_to_end(page)
    answer(page, "L", "R", "L")
    seen: list[int] = []

    def fail_with(status: int, times: int | None = None):
        def handle(route) -> None:  # type: ignore[no-untyped-def]
            if times is not None and len(seen) >= times:
                route.continue_()
                return
            seen.append(status)
            route.fulfill(status=status, content_type="application/json",
                          body='{"error": "refused by the test", "kind": "invalid"}' if status < 500 else "{}")
        return handle

    page.route("**/api/answer", fail_with(500))
    page.click("#submit")
    expect(page.locator("#warning")).to_contain_text("could not be saved just now", timeout=15_000)
    assert seen == [500] * 4 and not page.locator("#submit").is_disabled()  # gave up after 4, Next works again
    page.unroute("**/api/answer")

    seen.clear()
    page.route("**/api/answer", fail_with(400, times=1))
    page.click("#submit")
    expect(page.locator("#warning")).to_have_text("refused by the test")
    page.wait_for_timeout(1500)
    assert seen == [400]  # a 4xx is final: no retry
    page.unroute("**/api/answer")

    seen.clear()
    page.route("**/api/answer", fail_with(503, times=2))
    submit_and_wait(page)  # busy twice, then stored: the page moved on to the first trial
    expect(page.locator("#progress")).to_have_text("Video 1 of 3")
    assert seen == [503, 503]
    context.close()


def test_a_second_tab_says_its_answer_was_not_saved(server: Server, browser: Browser) -> None:
    context, first = start_practice(server, browser, "browser-tabs")
    second = context.new_page()
    second.goto(f"{server.url}/trial")
    expect(second.locator("#progress")).to_have_text("Practice video (not counted)")
    for page in (first, second):
        watch_to_end(page)
    answer(first, "L", "R", "L")
    submit_and_wait(first)
    answer(second, "M", "R", "M")
    second.click("#submit")
    expect(second.locator("#warning")).to_contain_text("already answered, perhaps in another tab")
    expect(second.locator("#status")).to_have_text("not saved")
    expect(second.locator("#continue")).to_be_visible()
    second.click("#continue")
    expect(second.locator("#progress")).to_have_text("Video 1 of 3")
    context.close()
