"""The exclusion rules on hand-made participants, each breaking exactly one rule."""

from typing import ClassVar

import pytest

from contracts.exclusion import (
    DUPLICATE_PLATFORM_ID,
    MISSING_TIMING,
    NOT_WATCHED,
    POSITION_LINING,
    SAME_MOST_LEAST,
    SPEEDER,
    ParticipantRow,
    TrialRow,
    exclusion_reasons,
)
from spinestudy.study import ExclusionRules

RULES = ExclusionRules()  # N = 3, speeders < 0.5 x clip time, lining >= 90 %


def trials(
    pid: str, answers: list[str], watched: bool = True, duration_s: float = 10.0, time_s: float | None = 100.0
) -> list[TrialRow]:
    """answers: "most least" panel pairs, e.g. "LR"; each trial took `time_s` from page load to answer."""
    return [TrialRow(pid, a[0], a[1], watched, duration_s, time_s) for a in answers]


def person(pid: str, platform_id: str | None = None) -> ParticipantRow:
    return ParticipantRow(pid, "prolific", platform_id or pid)


VARIED = ["LR", "MR", "RL", "LM", "ML", "RM", "LR", "MR", "RL", "LM"]  # 10 trials, most shares L/M/R = 4/3/3


def test_an_attentive_participant_is_included() -> None:
    assert exclusion_reasons([person("a")], trials("a", VARIED), RULES) == {"a": []}


def test_same_most_least_three_times_is_the_papers_rule() -> None:
    two = [*VARIED[:8], "LL", "MM"]
    three = [*VARIED[:7], "LL", "MM", "RR"]
    got = exclusion_reasons([person("two"), person("three")], trials("two", two) + trials("three", three), RULES)
    assert got == {"two": [], "three": [SAME_MOST_LEAST]}
    assert exclusion_reasons(
        [person("x")], trials("x", three), RULES.model_copy(update={"same_most_least_min_trials": 4})
    ) == {"x": []}


def test_one_unwatched_clip_excludes() -> None:
    rows = trials("a", VARIED[:9]) + trials("a", ["LR"], watched=False)
    assert exclusion_reasons([person("a")], rows, RULES) == {"a": [NOT_WATCHED]}


def test_speeders_are_below_the_fraction_of_summed_clip_time() -> None:
    # 10 clips x 10 s = 100 s; half of it is 50 s, so 4.9 s per trial is too fast and 5 s is not
    rows = trials("fast", VARIED, time_s=4.9) + trials("ok", VARIED, time_s=5.0)
    got = exclusion_reasons([person("fast"), person("ok")], rows, RULES)
    assert got == {"fast": [SPEEDER], "ok": []}


def test_a_participant_watching_30_percent_of_each_clip_is_a_speeder_however_long_the_checks_took() -> None:
    """18 clips of 10 s, each watched for 3 s after a 1 s page load and answered 0.2 s later: 4.2 s per trial,
    75.6 s against the 90 s threshold. Two attention checks of 10 s in between stretched the span from the first
    page load to the last answer to 93.7 s, which a rule measuring that span against the 18 clips passed."""
    rows = trials("watcher", (VARIED * 2)[:18], time_s=1.0 + 0.3 * 10.0 + 0.2)
    assert sum(row.time_s or 0.0 for row in rows) == pytest.approx(75.6)
    assert exclusion_reasons([person("watcher")], rows, RULES) == {"watcher": [SPEEDER]}
    attentive = trials("attentive", (VARIED * 2)[:18], time_s=1.0 + 10.0 + 1.0)
    assert exclusion_reasons([person("attentive")], attentive, RULES) == {"attentive": []}


def test_answers_without_a_measurable_total_time_are_missing_timing_as_the_analysis_flags_them() -> None:
    import pandas as pd

    from analysis.exclusions import exclusions

    got = exclusion_reasons([person("untimed"), person("silent")], trials("untimed", VARIED, time_s=None), RULES)
    assert got == {"untimed": [MISSING_TIMING], "silent": []}  # no answers: nothing for the speeder rule to judge
    off = RULES.model_copy(update={"speeder_fraction": 0.0})
    assert exclusion_reasons([person("untimed")], trials("untimed", VARIED, time_s=None), off) == {"untimed": []}

    class Clips:  # the manifest's clip durations are all the analysis reads of it
        clips: ClassVar = [type("Clip", (), {"clip_id": f"c{i}", "duration_s": 10.0}) for i in range(len(VARIED))]

    start = pd.Timestamp("2026-01-01T10:00:00Z")
    frame = pd.DataFrame({
        "participant_id": "untimed", "platform": "prolific", "clip_id": [f"c{i}" for i in range(len(VARIED))],
        "most_natural_panel": [a[0] for a in VARIED], "least_natural_panel": [a[1] for a in VARIED],
        "watched_to_end": True, "exclusion_reason": "", "failed_attention_checks": 0,
        "started_at": [start + pd.Timedelta(minutes=i) for i in range(len(VARIED))],
        "answered_at": [start + pd.Timedelta(minutes=i, seconds=30) for i in range(len(VARIED))],
    })  # fmt: skip
    frame.loc[3, "answered_at"] = pd.NaT
    table = exclusions(frame, Clips(), RULES)  # type: ignore[arg-type]
    assert table["reason"].tolist() == [MISSING_TIMING]  # the analysis and the survey agree


def test_position_lining_at_ninety_percent() -> None:
    nine = ["LR"] * 9 + ["MR"]  # 9 of 10 = 90 %
    eight = ["LR"] * 8 + ["MR", "RL"]
    got = exclusion_reasons([person("nine"), person("eight")], trials("nine", nine) + trials("eight", eight), RULES)
    assert got == {"nine": [POSITION_LINING], "eight": []}


def test_share_rules_wait_for_three_trials() -> None:
    assert exclusion_reasons([person("a")], trials("a", ["LR", "LR"]), RULES) == {"a": []}


def test_duplicate_platform_ids_exclude_both_records() -> None:
    people = [person("1", platform_id="P"), person("2", platform_id="P"), person("3", platform_id="Q")]
    rows = trials("1", VARIED) + trials("2", VARIED) + trials("3", VARIED)
    assert exclusion_reasons(people, rows, RULES) == {
        "1": [DUPLICATE_PLATFORM_ID],
        "2": [DUPLICATE_PLATFORM_ID],
        "3": [],
    }
    anonymous = [ParticipantRow("4", "anonymous", ""), ParticipantRow("5", "anonymous", "")]
    assert exclusion_reasons(anonymous, [], RULES) == {"4": [], "5": []}


def test_disabled_rules_exclude_nobody() -> None:
    off = ExclusionRules(
        same_most_least_min_trials=0,
        require_watched_to_end=False,
        speeder_fraction=0.0,
        position_lining_share=0.0,
        exclude_duplicate_platform_ids=False,
    )
    rows = trials("a", ["LL"] * 10, watched=False, time_s=0.1)
    people = [person("a", "P"), person("b", "P")]
    assert exclusion_reasons(people, rows, off) == {"a": [], "b": []}
