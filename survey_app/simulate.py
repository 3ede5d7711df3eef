"""Simulated participants driving the real survey, over HTTP or straight into the database.

Over HTTP each participant is one cookie jar going through the same pages a
browser does (consent, screen check, practice, trials), with CSRF tokens and
playback events, and retries every request until the server answers, as the
trial page's JavaScript does, reading each trial from the survey's `/trial.json`.
Choices come from contracts.preferences (`draw_choices`), the known-preference
model the analysis must recover, drawn for the whole study from its seed: the
offline export (analysis.participants) draws the same answers from the same seed.
"""

from __future__ import annotations

import re
import secrets
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from typing import Literal

import httpx
import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError
from sqlalchemy.orm import Session
from tqdm import tqdm

from contracts.manifest import Manifest
from contracts.preferences import PAGE_LOAD_S, Preferences, Responder, StudyChoices, draw_choices, rating_lean
from contracts.questionnaire import form_fields, parse_answers
from spinestudy.errors import SpineStudyError
from spinestudy.questionnaires import Block, asked_after, steps, strategy_blocks
from spinestudy.study import Study, SurveySettings
from survey_app import models, store
from survey_app.inputs import Answer as PostedAnswer
from survey_app.inputs import as_panel
from survey_app.models import utcnow
from survey_app.store import Identity

CSRF = re.compile(r'<meta name="csrf-token" content="([^"]+)"')
SOURCE = re.compile(r'<source src="([^"]+)"')
TRIAL_PAGE, TRIAL_JSON = "/trial", "/trial.json"  # the trial page, and the same trial as data
QUESTIONNAIRE = re.compile(r"/questionnaire/(before|after)/([a-z][a-z0-9_]*)")
QUESTIONNAIRE_KEY = re.compile(r'name="idempotency_key" value="([^"]+)"')
RATED = re.compile(r'<section id="rated" data-clip-id="([^"]+)"')
SCREEN = {"width": "1280", "height": "800"}
USER_AGENT = "Mozilla/5.0 (X11; Linux x86_64) AppleWebKit/537.36 (KHTML, like Gecko) Chrome/130.0 Safari/537.36"

ChoiceFn = Callable[[str], tuple[str, str, str, str]]  # clip_id -> most, least, interact, reason
PaceFn = Callable[[str], "Pace"]
RateFn = Callable[[str, str], dict[str, float]]  # (block, single-robot clip id) -> each item's lean in points
RETRIES = 2  # times a participant presses Try again on a clip the server says it did not deliver
OFFLINE_EVENT_LIMIT = 2**31 - 1  # simulate_db writes its own events; the per-trial cap guards the web API


class TrialForm(BaseModel):
    answer_url: str
    idempotency_key: str
    csrf_token: str


class TrialSource(BaseModel):
    url: str
    type: str


class TrialView(BaseModel):
    """The survey's `/trial.json` (survey_app.participant.trial_json), as much of it as a participant needs."""

    model_config = ConfigDict(extra="ignore", frozen=True)

    clip_id: str
    sources: tuple[TrialSource, ...]
    check: Literal["trap", "instructed"] | None
    instructed: dict[str, str] | None  # an instructed check's answers: most_natural, least_natural, interact
    form: TrialForm


def trial_view(response: httpx.Response) -> TrialView:
    """The trial the survey says is current; a reply of another shape is a clear error, not a KeyError."""
    try:
        return TrialView.model_validate(response.json())
    except (ValueError, ValidationError) as err:
        raise SpineStudyError(f"the survey's {TRIAL_JSON} is not a trial: {str(err).splitlines()[0]}") from None


@dataclass(frozen=True)
class Pace:
    """How one simulated participant watches one clip."""

    replays: int
    watch_s: float  # the clip once plus its replays
    latency_s: float  # from the first `ended` to the answer


@dataclass
class Outcome:
    """What one simulated participant saw acknowledged, for checks against the database."""

    participant_id: str
    acknowledged: dict[str, tuple[str, str, str]] = field(default_factory=dict)  # clip_id -> choices
    questionnaires: dict[str, dict[str, str]] = field(default_factory=dict)  # "occasion/block" -> fields, stored
    latencies_s: list[float] = field(default_factory=list)  # of answer POSTs
    downloaded_bytes: int = 0  # of clips, every byte read from the server
    errors: int = 0  # unexpected 4xx/5xx answers (a retried network failure is not one)
    problems: list[str] = field(default_factory=list)  # what each error was
    completed: bool = False

    def unexpected(self, what: str, response: httpx.Response) -> None:
        self.errors += 1
        self.problems.append(f"{self.participant_id} {what}: {response.status_code} {response.text[:200]}")


class Participant:
    """One browser's worth of state: cookies, the CSRF token, retries."""

    def __init__(self, http: httpx.Client, retry_for_s: float = 60.0) -> None:
        self.http = http
        self.retry_for_s = retry_for_s
        self.csrf = ""

    def request(self, method: str, url: str, **kwargs: object) -> httpx.Response:
        """Send until the server answers below 500, like the page's JavaScript; give up after `retry_for_s`."""
        deadline = time.monotonic() + self.retry_for_s
        delay = 0.05
        while True:
            try:
                response = self.http.request(method, url, follow_redirects=True, **kwargs)  # type: ignore[arg-type]
                if response.status_code < 500:
                    found = (
                        CSRF.search(response.text) if "text/html" in response.headers.get("content-type", "") else None
                    )
                    if found:
                        self.csrf = found.group(1)
                    return response
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                raise SpineStudyError(
                    f"the survey at {self.http.base_url} did not answer {method} {url} in {self.retry_for_s:.0f} s"
                )
            time.sleep(delay)
            delay = min(delay * 2, 1.0)

    def post_json(self, url: str, body: dict[str, object]) -> httpx.Response:
        return self.request("POST", url, json=body, headers={"X-CSRFToken": self.csrf})

    def post_form(self, url: str, form: dict[str, str]) -> httpx.Response:
        return self.request("POST", url, data={**form, "csrf_token": self.csrf})


def take_part(
    http: httpx.Client,
    participant_id: str,
    choice: ChoiceFn,
    rng: np.random.Generator,
    duplicate_share: float = 0.0,
    retry_for_s: float = 60.0,
    pace: PaceFn | None = None,
    trap_panels: dict[str, str] | None = None,
    questionnaires: dict[str, Block] | None = None,
    rate: RateFn | None = None,
) -> Outcome:
    """Complete the whole study as one Prolific participant; returns what was acknowledged.

    With `duplicate_share`, that share of answers is also re-posted: once with
    the same idempotency key (a retry) and once with a fresh key (a back-button
    re-post from a stale page). Neither may store a second answer. Each clip
    is downloaded, as the browser does, before it is "played". With `pace` the
    participant takes real time to watch and answer; without, they wait only as
    long as the server requires before it believes a clip ended (and the speeder
    rule will flag them). Attention checks are answered as instructed; trap
    clips by `trap_panels` (clip id -> the broken robot's panel); the
    questionnaire pages of the `questionnaires` blocks at random
    (contracts.questionnaire.form_fields).
    """
    me = Participant(http, retry_for_s)
    outcome = Outcome(participant_id)
    page = me.request(
        "GET", "/", params={"PROLIFIC_PID": participant_id, "STUDY_ID": "sim", "SESSION_ID": secrets.token_hex(6)}
    )
    if page.url.path == "/screen":
        page = me.post_form("/screen", SCREEN)
    if page.url.path == "/consent":
        page = me.post_form("/consent", {"consent": "accept"})
    page = answer_questionnaires(me, outcome, page, questionnaires or {}, rng, duplicate_share)
    if page.url.path == "/instructions":
        page = me.request("GET", "/start-practice")
    if page.url.path == TRIAL_PAGE:
        page = me.request("GET", TRIAL_JSON)
    while page.url.path == TRIAL_JSON:
        shown = trial_view(page)
        me.csrf = shown.form.csrf_token
        clip_id = shown.clip_id
        watching = pace(clip_id) if pace else Pace(0, 0.0, 0.0)
        source = shown.sources[0].url if shown.sources else None
        watch_clip(me, outcome, source, clip_id, watching, PAGE_LOAD_S if pace else 0.0)
        checked = attention_answer(shown.check, shown.instructed, (trap_panels or {}).get(clip_id))
        most, least, interact, reason = checked or choice(clip_id)
        body = {
            "clip_id": clip_id,
            "idempotency_key": shown.form.idempotency_key,
            "most_natural": most,
            "least_natural": least,
            "interact": interact,
            "reason": reason,
            "confirm_same": True,
        }
        started = time.perf_counter()
        response = me.post_json(shown.form.answer_url, body)
        outcome.latencies_s.append(time.perf_counter() - started)
        next_page = "/"
        if response.status_code == 200:
            outcome.acknowledged[clip_id] = (most, least, interact)
            next_page = response.json()["next"]
        else:
            outcome.unexpected(f"answer {clip_id}", response)
        if rng.random() < duplicate_share:
            retry = me.post_json(shown.form.answer_url, body)
            if retry.status_code != 200:
                outcome.unexpected(f"retried answer {clip_id}", retry)
            stale = me.post_json(shown.form.answer_url, {**body, "idempotency_key": secrets.token_urlsafe(24)})
            if stale.status_code != 409:
                outcome.unexpected(f"stale answer {clip_id}", stale)
        page = me.request("GET", TRIAL_JSON if next_page == TRIAL_PAGE else next_page)
    page = answer_questionnaires(me, outcome, page, questionnaires or {}, rng, duplicate_share, pace, rate)
    outcome.completed = page.url.path == "/complete"
    return outcome


def answer_questionnaires(
    me: Participant,
    outcome: Outcome,
    page: httpx.Response,
    blocks: dict[str, Block],
    rng: np.random.Generator,
    duplicate_share: float,
    pace: PaceFn | None = None,
    rate: RateFn | None = None,
) -> httpx.Response:
    """Answer questionnaire pages while the survey shows them; returns the page after them.

    A page is acknowledged when its post lands on another page (the server
    stored it and redirected); with `duplicate_share` that share is posted
    again with its key (a retry) and with a fresh one (a stale tab), neither
    of which may store anything.
    """
    while (found := QUESTIONNAIRE.fullmatch(page.url.path)) is not None and page.status_code == 200:
        occasion, name = found.groups()
        if name not in blocks:
            outcome.unexpected(f"questionnaire {name} (not in the blocks given)", page)
            return page
        rated = rated_clip(page)
        extra: dict[str, str] = {}
        lean: dict[str, float] = {}
        if rated is not None:  # a per-strategy page: watch its robot first, as the page requires
            clip_id = rated
            source = SOURCE.search(page.text)
            watching = pace(clip_id) if pace else Pace(0, 0.0, 0.0)
            watch_clip(me, outcome, source.group(1) if source else None, clip_id, watching, 0.0)
            extra, lean = {"clip_id": clip_id}, (rate(name, clip_id) if rate else {})
        fields = form_fields(blocks[name], rng, lean)
        key = QUESTIONNAIRE_KEY.search(page.text).group(1)  # type: ignore[union-attr]
        answered = me.post_form(page.url.path, {**fields, **extra, "idempotency_key": key})
        if answered.status_code != 200 or (rated_clip(answered) == rated and answered.url.path == page.url.path):
            outcome.unexpected(f"questionnaire {name}", answered)
            return answered
        outcome.questionnaires[f"{occasion}/{name}" + (f"/{extra['clip_id']}" if extra else "")] = fields
        if rng.random() < duplicate_share:
            for again in (key, secrets.token_urlsafe(24)):
                repeated = me.post_form(page.url.path, {**fields, **extra, "idempotency_key": again})
                if repeated.url.path != answered.url.path or rated_clip(repeated) != rated_clip(answered):
                    outcome.unexpected(f"repeated questionnaire {name}", repeated)
        page = answered
    return page


def rated_clip(page: httpx.Response) -> str | None:
    """The single-robot clip a per-strategy questionnaire page rates; None on any other page."""
    found = RATED.search(page.text)
    return None if found is None else found.group(1)


def watch_clip(
    me: Participant, outcome: Outcome, source: str | None, clip_id: str, watching: Pace, page_load_s: float
) -> None:
    """Download the clip at `source` as the player does, play it (and its replays) and report `ended` until the
    server believes it, pressing Try again when it says the clip never arrived; then take the answer's time."""
    download(me, outcome, clip_id, source)  # the video element's preload
    time.sleep(page_load_s)
    for _ in range(1 + watching.replays):
        for attempt in range(1 + RETRIES):
            played = me.post_json("/api/event", {"clip_id": clip_id, "kind": "play", "media_time_s": 0.0})
            if played.status_code != 200:
                outcome.unexpected(f"play {clip_id}", played)
            time.sleep(watching.watch_s / (1 + watching.replays))
            ended = me.post_json("/api/event", {"clip_id": clip_id, "kind": "ended", "media_time_s": None})
            while ended.status_code == 409 and ended.json().get("wait_s", 0) > 0:  # the server says: not yet
                time.sleep(ended.json()["wait_s"])
                ended = me.post_json("/api/event", {"clip_id": clip_id, "kind": "ended", "media_time_s": None})
            if ended.status_code == 200 or attempt == RETRIES or not ended.json().get("retry"):
                break
            # the server never finished sending the clip (e.g. killed mid-response): Try again, as the page does
            me.post_json("/api/retry", {"clip_id": clip_id})
            download(me, outcome, clip_id, source)
        if ended.status_code != 200:
            outcome.unexpected(f"ended {clip_id}", ended)
    time.sleep(watching.latency_s)


def download(me: Participant, outcome: Outcome, clip_id: str, url: str | None) -> None:
    """Read a clip in full from its per-assignment URL, as the browser's player does."""
    if url is None:
        return
    video = me.request("GET", url)
    outcome.downloaded_bytes += len(video.content)
    if video.status_code != 200:
        outcome.unexpected(f"video {clip_id}", video)


def attention_answer(
    check: str | None, instructed: dict[str, str] | None, trap_panel: str | None
) -> tuple[str, str, str, str] | None:
    """The answer an attentive participant gives to an attention check: a trap's broken robot (`trap_panel`, as
    they see it) as the least natural, an instructed check's named answers; None for a normal trial."""
    if check == "trap":
        least = trap_panel or "R"
        other = next(panel for panel in "LMR" if panel != least)
        return other, least, other, ""
    if check == "instructed" and instructed is not None:
        return instructed["most_natural"], instructed["least_natural"], instructed["interact"], ""
    return None


def preference_chooser(manifest: Manifest, choices: StudyChoices, participant: int) -> ChoiceFn:
    """Participant number `participant`'s answers, as drawn for the whole study; the practice clip's are fixed."""

    def chooser(clip_id: str) -> tuple[str, str, str, str]:
        if clip_id == manifest.practice.clip_id:
            return "L", "R", "L", ""
        answer = choices.answer(participant, clip_id)
        return answer.most, answer.least, answer.interact, answer.reason

    return chooser


def preference_rating(manifest: Manifest, prefs: Preferences, blocks: dict[str, Block]) -> RateFn:
    """A per-strategy page's lean from the preferences: the robot's utility raises its sub-scales' ratings."""
    solo = {clip.clip_id: clip for clip in manifest.solo}

    def rate(block: str, clip_id: str) -> dict[str, float]:
        clip = solo[clip_id]
        return rating_lean(prefs, blocks[block], clip.gait, clip.panels[0], manifest.baseline)

    return rate


def preference_pace(manifest: Manifest, prefs: Preferences, responder: Responder, rng: np.random.Generator) -> PaceFn:
    """Replays and answer latency as contracts.preferences models them; the careless never replay and answer fast."""
    durations = {clip.clip_id: clip.duration_s for clip in (manifest.practice, *manifest.clips, *manifest.attention)}

    def pace(clip_id: str) -> Pace:
        duration = durations.get(clip_id, manifest.practice.duration_s)  # instructed checks show the practice clip
        if responder.careless:
            return Pace(0, duration, float(rng.uniform(0.2, 0.6)))
        replays = int(rng.poisson(prefs.replay_mean))
        return Pace(replays, duration * (1 + replays), float(rng.exponential(prefs.latency_mean_s)))

    return pace


def simulate_http(
    url: str,
    manifest: Manifest,
    prefs: Preferences,
    n: int,
    seed: int,
    concurrency: int = 8,
    realtime: bool = False,
    questionnaires: dict[str, Block] | None = None,
) -> list[Outcome]:
    """`n` participants with known preferences complete the survey at `url`, `concurrency` at a time.

    With `realtime` they watch every clip for its duration, so the server's
    clock sees plausible times; without, they are instant (speeders).
    """
    prefs.check_covers(sorted({c.gait for c in manifest.clips}), sorted({s for c in manifest.clips for s in c.panels}))
    choices = draw_choices(manifest.clips, prefs, n, np.random.default_rng(seed))
    rngs = [np.random.default_rng([seed, i]) for i in range(n)]

    def one(i: int) -> Outcome:
        rng = rngs[i]
        with httpx.Client(base_url=url, headers={"User-Agent": USER_AGENT}, timeout=30.0) as http:
            chooser = preference_chooser(manifest, choices, i)
            pace = preference_pace(manifest, prefs, choices.responders[i], rng) if realtime else None
            traps = {clip.clip_id: clip.broken_panel or "" for clip in manifest.attention}
            return take_part(
                http,
                f"sim{seed}x{i:06d}",
                chooser,
                rng,
                pace=pace,
                trap_panels=traps,
                questionnaires=questionnaires,
                rate=preference_rating(manifest, prefs, questionnaires or {}),
            )

    with ThreadPoolExecutor(max_workers=concurrency) as pool:
        return list(tqdm(pool.map(one, range(n)), total=n, desc="participants", unit="p"))


def simulate_db(
    session: Session, study_id: int, manifest: Manifest, prefs: Preferences, n: int, seed: int, study: Study
) -> int:
    """Write `n` participants straight into the database through the survey's own rules; returns answers stored.

    Times follow a simulated clock (page load, watching, replays, latency), one
    participant starting every minute up to now, so the timing rules see
    plausible participants.
    """
    prefs.check_covers(sorted({c.gait for c in manifest.clips}), sorted({s for c in manifest.clips for s in c.panels}))
    settings = study.survey
    stored = 0
    first_start = utcnow() - timedelta(minutes=n + 60)
    files = {clip.clip_id: clip.path for clip in (manifest.practice, *manifest.clips, *manifest.attention)}
    watch = store.WatchRules(OFFLINE_EVENT_LIMIT, settings.min_watch_fraction)
    rules = store.AnswerRules("allow", settings.attention.fail_limit, asked_after(settings.questionnaires))
    choices = draw_choices(manifest.clips, prefs, n, np.random.default_rng(seed))
    for i in tqdm(range(n), desc="participants", unit="p"):
        rng = np.random.default_rng([seed, i])
        chooser = preference_chooser(manifest, choices, i)
        pace = preference_pace(manifest, prefs, choices.responders[i], rng)
        clock = first_start + timedelta(minutes=i)
        identity = Identity("prolific", f"sim{seed}x{i:06d}", "sim", "db")
        if store.find_participant(session, study_id, identity) is not None:
            raise SpineStudyError(f"participant {identity.key} already exists; use another --seed")
        participant = store.add_participant(session, study_id, identity, "given", at=clock)
        store.record_screen(participant, store.Screen(1280, 800, "simulated", "desktop"))
        abandon = timedelta(minutes=settings.abandon_after_min)
        store.assign(session, participant, settings.attention, abandon, clock, study.rated_gait())
        clock = submit_questionnaires(session, participant, settings, "before", rng, clock)
        while (assignment := store.current_assignment(session, participant.id)) is not None:
            clip_id = assignment.stimulus.clip_id
            watching = pace(clip_id)
            store.stamp_started(session, assignment.id, at=clock)
            size = files.get(clip_id, manifest.practice.path).stat().st_size
            delivery = store.open_delivery(session, assignment.id, "webm", size, 0, "app", at=clock)
            store.close_delivery(session, delivery, size, at=clock)  # the browser downloads the whole clip
            clock += timedelta(seconds=PAGE_LOAD_S)
            for _ in range(1 + watching.replays):
                store.record_event(session, participant, clip_id, "play", 0.0, watch, at=clock)
                clock += timedelta(seconds=watching.watch_s / (1 + watching.replays))
                store.record_event(
                    session, participant, clip_id, "ended", assignment.stimulus.duration_s, watch, at=clock
                )
            clock += timedelta(seconds=watching.latency_s)
            if assignment.trial_index >= store.SOLO_INDEX:
                rate_solo(session, participant, assignment, study, prefs, rng, clock)
                continue
            expected = assignment.expected_answer
            if expected is None:
                most, least, interact, reason = chooser(clip_id)
            elif len(expected) == 1:  # a trap: its broken robot is the least natural
                other = next(panel for panel in "LMR" if panel != expected)
                most, least, interact, reason = other, expected, other, ""
            else:
                (most, least, interact), reason = tuple(expected), ""
            answer = PostedAnswer(
                clip_id=clip_id,
                idempotency_key=secrets.token_urlsafe(24),
                most_natural=as_panel(most),
                least_natural=as_panel(least),
                interact=as_panel(interact),
                reason=reason,
                confirm_same=True,
            )
            store.submit_answer(session, participant, answer, rules, at=clock)
            stored += assignment.trial_index >= 0 and expected is None
        submit_questionnaires(session, participant, settings, "after", rng, clock)
    return stored


QUESTIONNAIRE_PAGE_S = 20.0  # a simulated participant's time on one questionnaire page


def rate_solo(
    session: Session,
    participant: models.Participant,
    assignment: models.Assignment,
    study: Study,
    prefs: Preferences,
    rng: np.random.Generator,
    clock: datetime,
) -> None:
    """Rate the single-robot clip just watched on the per-strategy block, leaning by the preferences."""
    name = strategy_blocks(study.survey.questionnaires)[0]
    block = study.survey.questionnaires[name]
    strategy = assignment.stimulus.panels
    lean = rating_lean(prefs, block, assignment.stimulus.gait, strategy, study.baseline)
    answers = parse_answers(block, form_fields(block, rng, lean))
    page = store.QuestionnairePage(name, "after", strategy, assignment.id)
    last = len(store.open_assignments(session, participant.id)) == 1 and not steps(study.survey.questionnaires, "after")
    store.submit_questionnaire(session, participant, page, secrets.token_urlsafe(24), answers, last, clock)


def submit_questionnaires(
    session: Session,
    participant: models.Participant,
    settings: SurveySettings,
    occasion: str,
    rng: np.random.Generator,
    clock: datetime,
) -> datetime:
    """Answer the blocks asked at `occasion` as the pages would post them; the last one after the trials
    completes the study. Returns the clock after them."""
    names = steps(settings.questionnaires, occasion)
    for place, name in enumerate(names):
        block = settings.questionnaires[name]
        clock += timedelta(seconds=QUESTIONNAIRE_PAGE_S)
        answers = parse_answers(block, form_fields(block, rng))
        page = store.QuestionnairePage(name, occasion)
        finishes = occasion == "after" and place == len(names) - 1
        store.submit_questionnaire(session, participant, page, secrets.token_urlsafe(24), answers, finishes, clock)
    return clock
