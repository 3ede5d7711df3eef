"""Participants in Debian's headless Chromium, driven by Playwright.

The video must really play (currentTime advancing) and the server must accept
its `ended` before the answer controls unlock; a reload mid-study resumes the
same trial. The study here has two instructed attention checks (places 1 and
2), needs 80 % of a clip's duration from play to ended on the server's clock,
and sends screened-out and technical-problem participants back to a
(intercepted) Prolific URL with their codes.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from playwright.sync_api import Browser, Page, expect, sync_playwright
from sqlalchemy import select

from survey_app.config import SurveyConfig
from survey_app.db import make_engine, session_factory
from survey_app.models import Assignment, MediaDelivery, Participant
from tests.survey.conftest import REPO, STUDY_TOML, Server, build_stimuli
from tests.survey.pages import checked_answer

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]
ARTIFACTS = REPO / "test-artifacts"
DOC_SCREENSHOT = REPO / "docs" / "survey-trial.png"
ANSWER_CONTROLS = "#answer input, #answer textarea, #submit"


PROLIFIC = "https://app.prolific.test"
BROWSER_STUDY = (
    STUDY_TOML.replace("min_watch_fraction = 0.05", "min_watch_fraction = 0.8")
    .replace(
        STUDY_TOML[STUDY_TOML.index("[survey.attention]") : STUDY_TOML.index("[exclusion]")],
        f"""[survey.attention]
count = 2
positions = [1, 2]
kind = "instructed"
fail_limit = 2

[survey.endings.screened_out]
code = "SMALL-77"
url = "{PROLIFIC}/submissions/complete?cc={{code}}"

[survey.endings.technical_problem]
code = "TECH-88"
url = "{PROLIFIC}/submissions/complete?cc={{code}}"

[survey.endings.failed_attention]
code = "ATTN-99"

""",
    )
    .replace("[survey]\n", "[survey]\nmax_playback_failures = 2\nmax_stall_s = 3.0\n")
)
TOTAL = 5  # 3 trials + 2 attention checks


@contextmanager
def browser_study_server(stimuli: Path, folder: Path) -> Iterator[Server]:
    """The browser study on `stimuli`, under gunicorn, with its own SQLite database in `folder`."""
    (folder / "study.toml").write_text(BROWSER_STUDY)
    config = SurveyConfig(f"sqlite:///{folder / 'survey.db'}", stimuli, folder / "study.toml")
    running = Server(config, workers=2)
    running.start()
    try:
        yield running
    finally:
        running.stop()


@pytest.fixture(scope="module")
def server(stimuli: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    with browser_study_server(stimuli, tmp_path_factory.mktemp("browser")) as running:
        yield running


SHORT_CLIP_S = 1.0  # long enough for watch_to_end's two 0.3 s looks and the 80 % rule; half the shared clips


@pytest.fixture(scope="module")
def short_clip_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """The browser study on 1 s clips, for a test that watches 20 of them in real time."""
    stimuli = build_stimuli(tmp_path_factory.mktemp("short-clips"), clip_s=SHORT_CLIP_S)
    with browser_study_server(stimuli, tmp_path_factory.mktemp("browser-short")) as running:
        yield running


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
    undone = "() => { const v = document.getElementById('clip'); return v.currentTime < v.duration - 0.5; }"
    page.wait_for_function(undone, timeout=5_000)  # the page's seeking handler puts it back, or this times out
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
    page.wait_for_function(
        f"() => document.getElementById('clip').currentTime > {early} + 0.3 || window.__endedAt !== null"
    )
    later = page.evaluate("document.getElementById('clip').currentTime")
    assert later > early, "the video is not playing"
    duration = page.evaluate("document.getElementById('clip').duration")
    expect(page.locator("#submit")).to_be_enabled(
        timeout=(duration + 8.0) * 1000
    )  # a real 10 s clip with SCREENSHOT_CLIP_ENV
    ended_at = page.evaluate("window.__endedAt")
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


def finish(page: Page, videos: int) -> None:
    """Watch and answer each of the next `videos` (no attention checks among them)."""
    for _ in range(videos):
        watch_to_end(page)
        answer(page, "L", "R", "M")
        submit_and_wait(page)


def answer_check(page: Page, fail: bool = False) -> None:
    """Follow (or, failing, ignore) an attention check's instruction."""
    assert page.locator("#instruction").is_visible()
    most, least, interact, _ = checked_answer(page.content(), None)  # type: ignore[misc]
    if fail:
        most, least = least, most
    answer(page, most, least, interact)


def test_a_participant_completes_the_study_with_attention_checks_in_chromium(server: Server, browser: Browser) -> None:
    ARTIFACTS.mkdir(exist_ok=True)
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.goto(f"{server.url}/?PROLIFIC_PID=browser1&STUDY_ID=S&SESSION_ID=X")
    expect(page.locator("h1")).to_have_text("Information and consent")
    page.click("#accept")
    page.wait_for_url("**/instructions")
    expect(page.locator("main")).to_contain_text("2 of the videos are attention checks")
    page.click("#start-practice")
    expect(page.locator("#progress")).to_have_text("Practice video (not counted)")
    video = page.locator("#clip")
    assert video.evaluate("v => v.muted && v.hasAttribute('playsinline') && !v.controls")
    assert video.evaluate("v => [...v.querySelectorAll('source')].map(s => s.type)") == ["video/webm", "video/mp4"]
    try_to_skip_ahead(page)
    watch_to_end(page)
    answer(page, "L", "R", "L")
    submit_and_wait(page)

    expect(page.locator("#progress")).to_have_text(f"Video 1 of {TOTAL}")
    expect(page.locator("#time-left")).to_contain_text("min left")
    watch_to_end(page)
    answer(page, "M", "M", "M")  # most == least: the warn policy asks to confirm
    page.click("#submit")
    expect(page.locator("#warning")).to_contain_text("same robot as most and least natural")
    expect(page.locator("#submit")).to_have_text("Yes, submit anyway")
    submit_and_wait(page)

    expect(page.locator("#progress")).to_have_text(f"Video 2 of {TOTAL}")
    assert page.get_attribute("#progress-bar", "value") == "1"
    clip_before = page.get_attribute("#trial", "data-clip-id")
    page.reload()
    expect(page.locator("#progress")).to_have_text(f"Video 2 of {TOTAL}")
    assert page.get_attribute("#trial", "data-clip-id") == clip_before
    watch_to_end(page)
    answer_check(page)  # attention check 1 of 2
    submit_and_wait(page)

    expect(page.locator("#progress")).to_have_text(f"Video 3 of {TOTAL}")
    watch_to_end(page)
    answer_check(page)
    submit_and_wait(page)

    expect(page.locator("#progress")).to_have_text(f"Video 4 of {TOTAL}")
    watch_to_end(page)
    answer(page, "R", "L", "R", reason="The right one's back <moves> like a dog's.")
    submit_and_wait(page)

    expect(page.locator("#progress")).to_have_text(f"Video 5 of {TOTAL}")
    watch_to_end(page)
    answer(page, "L", "M", "L")
    submit_and_wait(page)

    expect(page.locator("#code")).to_have_text("TEST-DONE-42")
    page.screenshot(path=str(ARTIFACTS / "survey-complete.png"))
    page.close()


def start_trials(server: Server, browser: Browser, pid: str) -> tuple[object, Page]:
    """Consent and the practice, done: the page is on the first counted video."""
    context, page = start_practice(server, browser, pid)
    watch_to_end(page)
    answer(page, "L", "R", "L")
    submit_and_wait(page)
    expect(page.locator("#progress")).to_have_text(f"Video 1 of {TOTAL}")
    return context, page


def test_failing_both_attention_checks_ends_with_their_code(server: Server, browser: Browser) -> None:
    context, page = start_trials(server, browser, "browser-inattentive")
    watch_to_end(page)
    answer(page, "L", "R", "M")
    submit_and_wait(page)
    for _ in range(2):
        watch_to_end(page)
        answer_check(page, fail=True)
        submit_and_wait(page)
    expect(page.locator("#code")).to_have_text("ATTN-99")
    assert page.url.endswith("/failed-attention")
    context.close()


def returned_to_prolific(context: object) -> list[str]:
    """Intercept the recruiting platform: the redirect's URL is what counts."""
    seen: list[str] = []

    def handle(route) -> None:  # type: ignore[no-untyped-def]
        seen.append(route.request.url)
        route.fulfill(status=200, content_type="text/html", body="<h1>Prolific</h1>")

    context.route(f"{PROLIFIC}/**", handle)  # type: ignore[attr-defined]
    return seen


def entered(server: Server, browser: Browser, pid: str, media=None) -> tuple[object, Page]:  # type: ignore[no-untyped-def]
    """Consented and on the instructions page (which fetches the practice clip), `media` routing every clip request."""
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    if media is not None:
        context.route("**/media/**", media)
    page = context.new_page()
    page.goto(f"{server.url}/?PROLIFIC_PID={pid}&STUDY_ID=S&SESSION_ID=X")
    page.click("#accept")
    page.wait_for_url("**/instructions")
    return context, page


def trouble_route(trouble: str, delivered: bool):  # type: ignore[no-untyped-def]
    """A clip request that fails (`broken`) or never answers (`stalled`), after the server sent the clip or not."""

    def handle(route) -> None:  # type: ignore[no-untyped-def]
        if delivered:
            route.fetch()  # the server sends the whole clip (and credits it); the browser never gets it intact
        if trouble == "broken":
            if delivered:
                route.fulfill(status=200, content_type="video/webm", body=b"\x1a\x45\xdf\xa3" + b"\x00" * 4096)
            else:
                route.abort()
        # stalled: no answer at all

    return handle


@pytest.mark.parametrize("trouble", ["broken", "stalled"])
def test_a_clip_the_server_sent_that_will_not_play_reaches_the_technical_problem_code(
    server: Server, browser: Browser, trouble: str
) -> None:
    context, page = entered(server, browser, f"browser-{trouble}", trouble_route(trouble, delivered=True))
    seen = returned_to_prolific(context)
    page.click("#start-practice")
    page.click("#play")
    expect(page.locator("#buffering")).to_be_visible(timeout=10_000)
    page.wait_for_url("**/technical-problem", timeout=30_000)
    expect(page.locator("#code")).to_have_text("TECH-88")
    page.wait_for_url(f"{PROLIFIC}/**", timeout=10_000)
    assert seen == [f"{PROLIFIC}/submissions/complete?cc=TECH-88"]
    context.close()


def retry_and_finish_the_practice(page: Page) -> None:
    """Press Try again; the practice trial starts afresh, plays, and its answer moves on to the first video."""
    page.click("#retry")
    page.wait_for_load_state("load")
    expect(page.locator("#retry")).to_be_hidden()
    watch_to_end(page)
    answer(page, "L", "R", "L")
    submit_and_wait(page)
    expect(page.locator("#progress")).to_have_text(f"Video 1 of {TOTAL}")


@pytest.mark.parametrize("trouble", ["broken", "stalled"])
def test_a_clip_that_never_arrived_offers_a_retry_not_the_code_and_the_retry_goes_on(
    server: Server, browser: Browser, trouble: str
) -> None:
    """Failures or a stall with no bytes of the clip delivered: the page offers Try again, which works."""
    context, page = entered(server, browser, f"browser-unearned-{trouble}", trouble_route(trouble, delivered=False))
    page.click("#start-practice")
    page.click("#play")
    expect(page.locator("#retry")).to_be_visible(timeout=30_000)
    expect(page.locator("#warning")).to_contain_text("did not reach your browser")
    assert page.url.endswith("/trial")
    context.unroute("**/media/**")  # type: ignore[attr-defined]
    retry_and_finish_the_practice(page)
    context.close()


def test_the_event_limit_offers_the_trial_again_in_chromium(server: Server, browser: Browser) -> None:
    """A trial's 30 events used up (here by a script): Play is refused, Try again starts the trial afresh."""
    context, page = start_practice(server, browser, "browser-limit")
    page.evaluate("""async () => {
        const csrf = document.querySelector('meta[name="csrf-token"]').content;
        const clip = document.getElementById('trial').dataset.clipId;
        for (let i = 0; i < 30; i++) {
            await fetch('/api/event', {method: 'POST', credentials: 'same-origin',
                headers: {'Content-Type': 'application/json', 'X-CSRFToken': csrf},
                body: JSON.stringify({clip_id: clip, kind: 'pause', media_time_s: 0})});
        }
    }""")
    page.click("#play")
    expect(page.locator("#retry")).to_be_visible(timeout=10_000)
    expect(page.locator("#warning")).to_contain_text("limit of 30 playback events")
    page.evaluate("document.getElementById('clip').pause()")
    retry_and_finish_the_practice(page)
    context.close()


LOADING_WATCH = """() => {
    window.__loadingShown = false;
    document.addEventListener('DOMContentLoaded', () => {
        const notice = document.getElementById('buffering');
        if (!notice) return;
        new MutationObserver(() => { if (!notice.hidden) window.__loadingShown = true; })
            .observe(notice, {attributes: true, attributeFilter: ['hidden']});
    });
}"""


# a link with some latency and a bounded rate (loopback answers faster than any participant's network)
NETWORK = {"offline": False, "latency": 100, "downloadThroughput": 1_000_000, "uploadThroughput": 1_000_000}


def test_the_next_clip_is_preloaded_so_the_loading_notice_shows_on_at_most_1_of_20_clips(
    short_clip_server: Server, browser: Browser
) -> None:
    """Each clip is fetched before its trial (the practice's while the instructions are read, each next one while
    the current one is answered), so its page plays it from the browser's cache without waiting for the network."""
    clips, shown = 0, 0
    participant = 0
    while clips < 20:
        context, page = entered(short_clip_server, browser, f"browser-preload-{participant}")
        cdp = page.context.new_cdp_session(page)
        cdp.send("Network.enable")
        cdp.send("Network.emulateNetworkConditions", NETWORK)
        page.add_init_script(f"({LOADING_WATCH})()")
        page.wait_for_function("document.getElementById('next-clip').dataset.preloaded === 'done'")  # reading
        page.click("#start-practice")
        while clips < 20 and page.locator("#trial").count():
            watch_to_end(page)
            clips += 1
            shown += page.evaluate("window.__loadingShown")
            if page.locator("#instruction").count():
                answer_check(page)
            else:
                answer(page, "L", "R", "M")
            submit_and_wait(page)
        context.close()
        participant += 1
    assert shown <= 1, f"the loading notice showed on {shown} of {clips} clips"
    engine = make_engine(short_clip_server.config.database_url)
    with session_factory(engine, "read")() as session:  # every clip reached the server before its trial began
        rows = session.execute(
            select(Assignment.started_at, MediaDelivery.opened_at, MediaDelivery.end_byte, MediaDelivery.size)
            .join(MediaDelivery, MediaDelivery.assignment_id == Assignment.id)
            .join(Participant, Assignment.participant_id == Participant.id)
            .where(Participant.participant_key.startswith("browser-preload-"), Assignment.started_at.is_not(None))
        ).all()
    engine.dispose()
    assert len(rows) >= clips
    assert all(opened < began and end == size for began, opened, end, size in rows)  # played from the cache


def test_a_playback_rate_of_16_is_undone_and_refused(server: Server, browser: Browser) -> None:
    context, page = start_trials(server, browser, "browser-fast")
    page.click("#play")
    page.wait_for_function("() => document.getElementById('clip').currentTime > 0.1")
    page.evaluate("document.getElementById('clip').playbackRate = 16")
    page.wait_for_function("document.getElementById('clip').playbackRate === 1", timeout=5_000)  # the page undid it
    page.evaluate("() => { const v = document.getElementById('clip'); v.pause(); v.currentTime = 0; }")
    # an extension that pins 16x, so the page cannot undo it: the clip "ends" in 0.13 s,
    # and the server does not believe it
    page.evaluate("""() => { const v = document.getElementById('clip'); v.playbackRate = 16;
        Object.defineProperty(v, 'playbackRate', {get: () => 16, set: () => {}, configurable: true}); v.play(); }""")
    expect(page.locator("#warning")).to_contain_text("normal speed", timeout=10_000)
    assert all(controls_disabled(page))
    context.close()


def test_a_small_window_reaches_its_screen_out_code_and_redirect(server: Server, browser: Browser) -> None:
    context = browser.new_context(viewport={"width": 700, "height": 900})
    seen = returned_to_prolific(context)
    page = context.new_page()
    page.goto(f"{server.url}/?PROLIFIC_PID=browser-small&STUDY_ID=S&SESSION_ID=X")
    expect(page.locator("#too-small")).to_contain_text("yours is 700 × 900")  # before any consent page
    page.screenshot(path=str(ARTIFACTS / "survey-too-small.png"))
    page.click("#leave")
    expect(page.locator("#code")).to_have_text("SMALL-77")
    page.wait_for_url(f"{PROLIFIC}/**", timeout=10_000)
    assert seen == [f"{PROLIFIC}/submissions/complete?cc=SMALL-77"]
    context.close()


def test_a_window_made_too_small_pauses_the_trial_until_it_is_large_again(server: Server, browser: Browser) -> None:
    context, page = start_trials(server, browser, "browser-shrinks")
    page.click("#play")
    page.wait_for_function("() => document.getElementById('clip').currentTime > 0.2")
    page.set_viewport_size({"width": 390, "height": 800})
    expect(page.locator("#too-small")).to_be_visible()
    expect(page.locator("#too-small")).to_contain_text("make the window larger")
    page.wait_for_function("() => document.getElementById('clip').paused")
    assert all(controls_disabled(page)) and page.locator("#play").is_disabled()
    page.set_viewport_size({"width": 1280, "height": 800})
    expect(page.locator("#too-small")).to_be_hidden()
    expect(page.locator("#play")).to_be_enabled()
    page.evaluate("() => { const v = document.getElementById('clip'); v.currentTime = 0; }")
    watch_to_end(page)
    page.set_viewport_size({"width": 390, "height": 800})  # the answers unlocked, then the window shrinks again
    expect(page.locator("#too-small")).to_be_visible()
    assert all(controls_disabled(page))
    page.set_viewport_size({"width": 1280, "height": 800})
    expect(page.locator("#submit")).to_be_enabled()
    answer(page, "L", "R", "L")
    submit_and_wait(page)
    expect(page.locator("#progress")).to_have_text(f"Video 2 of {TOTAL}")
    context.close()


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
            route.fulfill(
                status=status,
                content_type="application/json",
                body='{"error": "refused by the test", "kind": "invalid"}' if status < 500 else "{}",
            )

        return handle

    page.route("**/api/answer", fail_with(500))
    page.click("#submit")
    expect(page.locator("#warning")).to_contain_text("could not be saved just now", timeout=15_000)
    assert seen == [500] * 4 and not page.locator("#submit").is_disabled()  # gave up after 4, Next works again
    page.unroute("**/api/answer")

    seen.clear()
    page.clock.install()  # the page's timers on Playwright's clock: a retry would be a timer, run below
    page.route("**/api/answer", fail_with(400, times=1))
    page.click("#submit")
    expect(page.locator("#warning")).to_have_text("refused by the test")
    page.clock.run_for(60_000)  # more than every backoff (at most 5 s) put together
    assert seen == [400]  # a 4xx is final: no retry
    page.unroute("**/api/answer")

    seen.clear()
    page.route("**/api/answer", fail_with(503, times=2))
    submit_and_wait(page)  # busy twice, then stored: the page moved on to the first trial
    expect(page.locator("#progress")).to_have_text(f"Video 1 of {TOTAL}")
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
    expect(second.locator("#progress")).to_have_text(f"Video 1 of {TOTAL}")
    context.close()
