"""The survey's own speeder verdict, from its database, agrees with the analysis' from the export: the rule
measures and thresholds the same trials, so a participant watching 30 % of each clip is caught however long
they spent between the trials (on attention checks, or a break)."""

from __future__ import annotations

import secrets
from datetime import UTC, datetime, timedelta

from flask import Flask

from analysis.exclusions import exclusions
from analysis.responses import check_responses
from spinestudy.study import ExclusionRules
from survey_app import store
from survey_app.context import services
from survey_app.export import participant_exclusions, responses_frame
from survey_app.inputs import Answer, as_panel
from survey_app.store import Identity

RULES = ExclusionRules()  # speeders below half the clips' time
PAGE_LOAD_S, LATENCY_S, GAP_S = 0.1, 0.1, 5.0


def _take_part(app: Flask, key: str, watched: float, start: datetime) -> None:
    """Every trial: a page load, `watched` of the clip from play to `ended`, an answer; then GAP_S elsewhere."""
    ext = services(app)
    settings = ext.study.survey
    watch = store.WatchRules(2**31 - 1, settings.min_watch_fraction)
    answering = store.AnswerRules("allow", settings.attention.fail_limit)
    manifest = ext.manifest
    files = {c.clip_id: c.path for c in (manifest.practice, *manifest.clips, *manifest.attention)}
    clock, trial = start, 0
    with ext.sessions() as session:
        person = store.add_participant(session, ext.study_id, Identity("prolific", key, "s", "x"), "given", clock)
        store.record_screen(person, store.Screen(1280, 800, "test", "desktop"))
        store.assign(session, person, settings.attention, timedelta(minutes=settings.abandon_after_min), at=clock)
        while (assignment := store.current_assignment(session, person.id)) is not None:
            clip = assignment.stimulus
            store.stamp_started(session, assignment.id, at=clock)
            size = files.get(clip.clip_id, manifest.practice.path).stat().st_size
            fmt = next(iter(clip.media()))  # the browser downloads the whole clip file
            delivery = store.open_delivery(session, assignment.id, fmt, size, 0, "app", at=clock)
            store.close_delivery(session, delivery, size, at=clock)
            clock += timedelta(seconds=PAGE_LOAD_S)
            store.record_event(session, person, clip.clip_id, "play", 0.0, watch, at=clock)
            clock += timedelta(seconds=watched * clip.duration_s)
            store.record_event(session, person, clip.clip_id, "ended", clip.duration_s, watch, at=clock)
            clock += timedelta(seconds=LATENCY_S)
            answer = Answer(
                clip_id=clip.clip_id,
                idempotency_key=secrets.token_urlsafe(24),
                most_natural=as_panel("LMR"[trial % 3]),  # no position-lining
                least_natural=as_panel("RLM"[trial % 3]),
                interact=as_panel("LMR"[trial % 3]),
                reason="",
                confirm_same=True,
            )
            store.submit_answer(session, person, answer, answering, at=clock)
            clock, trial = clock + timedelta(seconds=GAP_S), trial + 1


def test_the_30_percent_watcher_is_a_speeder_in_the_survey_and_the_analysis(app: Flask) -> None:
    start = datetime(2026, 3, 2, 9, 0, tzinfo=UTC)
    _take_part(app, "watcher-30", 0.3, start)  # 0.8 s a 2 s trial: below the 1 s threshold
    _take_part(app, "watcher-full", 1.0, start + timedelta(hours=1))  # 2.2 s a trial
    ext = services(app)
    with ext.sessions() as session:
        keys = {p.id: p.participant_key for p in store.participants(session)}
        survey = {keys[pid]: reasons for pid, reasons in participant_exclusions(session, RULES).items()}
        frame = responses_frame(session, ext.study.name, RULES)
    assert survey["watcher-30"] == ["speeder"] and survey["watcher-full"] == []
    mine = frame[frame["participant_id"].isin(["watcher-30", "watcher-full"])].reset_index(drop=True)
    spans = mine.groupby("participant_id").agg(first=("started_at", "min"), last=("answered_at", "max"))
    span_s = pd_seconds(spans.at["watcher-30", "last"]) - pd_seconds(spans.at["watcher-30", "first"])
    assert span_s > 0.5 * 2.0 * (mine["participant_id"] == "watcher-30").sum()  # the old span passed them
    table = exclusions(check_responses(mine, ext.manifest), ext.manifest, RULES).set_index("participant_id")
    assert table.at["watcher-30", "reason"] == "speeder" and table.at["watcher-full", "reason"] == ""


def pd_seconds(stamp: str) -> float:
    return datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp()
