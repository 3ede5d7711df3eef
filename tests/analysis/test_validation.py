"""What the export must say for the analysis to trust it: timing, participant ids, agreement with the manifest."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.analyse import analyse
from analysis.exclusions import exclusions
from analysis.participants import simulate_responses
from analysis.responses import check_responses
from contracts.manifest import Manifest
from contracts.preferences import Preferences
from spinestudy.errors import SpineStudyError
from spinestudy.study import Study, load_study
from tests.analysis.study_data import TRUE_UTILITIES


@pytest.fixture(scope="module")
def study() -> Study:
    return load_study(Path("data/study.toml"))


@pytest.fixture(scope="module")
def frame(manifest: Manifest) -> pd.DataFrame:
    """Twelve attentive participants: nobody is excluded until a test breaks something."""
    return simulate_responses(manifest, Preferences(utilities=TRUE_UTILITIES), 12, np.random.default_rng(2))[0]


@pytest.mark.parametrize("column", ["started_at", "answered_at"])
def test_a_blank_timestamp_flags_missing_timing(
    frame: pd.DataFrame, manifest: Manifest, study: Study, column: str
) -> None:
    """Without a time the speeder rule cannot fire, so the participant is flagged instead of passed."""
    person = frame["participant_id"].iloc[0]
    blanked = frame.copy()
    blanked.loc[blanked.index[blanked["participant_id"] == person][-1], column] = ""
    table = exclusions(check_responses(blanked, manifest), manifest, study.exclusion).set_index("participant_id")
    assert table.at[person, "reason"] == "missing-timing" and table.at[person, "excluded"]
    assert not table.drop(index=person)["excluded"].any()
    off = study.exclusion.model_copy(update={"speeder_fraction": 0.0})
    assert not exclusions(check_responses(blanked, manifest), manifest, off)["excluded"].any()
    removed = {r.rule: r.removed for r in analyse(blanked, manifest, study, n_resamples=20).hypotheses.exclusion_rules}
    assert removed["missing-timing"] == 1 and removed["speeder"] == 0


def test_a_fast_participant_is_a_speeder_with_times_and_missing_timing_without(
    frame: pd.DataFrame, manifest: Manifest, study: Study
) -> None:
    """3 s per 10 s clip: the speeder rule fires while every stamp is there; one blank and it cannot,
    so the flag takes its place, next to what the other rules find."""
    fast = frame.copy()
    person = fast["participant_id"].iloc[0]
    rows = fast.index[fast["participant_id"] == person]
    start = pd.Timestamp("2026-01-05T09:00:00Z")
    fast.loc[rows, "started_at"] = [(start + pd.Timedelta(seconds=3 * i)).isoformat() for i in range(len(rows))]
    fast.loc[rows, "answered_at"] = [(start + pd.Timedelta(seconds=3 * i + 2)).isoformat() for i in range(len(rows))]
    table = exclusions(check_responses(fast, manifest), manifest, study.exclusion).set_index("participant_id")
    assert table.at[person, "reason"] == "speeder"
    fast.loc[rows[3], "answered_at"] = ""
    fast.loc[rows, "watched_to_end"] = False
    table = exclusions(check_responses(fast, manifest), manifest, study.exclusion).set_index("participant_id")
    assert table.at[person, "reason"] == "not-watched;missing-timing"


def test_the_30_percent_watcher_is_a_speeder_as_the_survey_judges_them(
    frame: pd.DataFrame, manifest: Manifest, study: Study
) -> None:
    """Each 10 s clip watched for 3 s after a 1 s page load, answered 0.2 s later (4.2 s a trial, 75.6 s of the
    90 s threshold), with two 10 s attention checks between the trials: the first page load to the last answer
    spans 95.6 s, more than the threshold, but the trials measured are the trials thresholded."""
    watcher = frame.copy()
    person = watcher["participant_id"].iloc[0]
    rows = watcher.index[watcher["participant_id"] == person]
    start, trial_s, check_s = pd.Timestamp("2026-01-05T09:00:00Z"), 4.2, 10.0
    starts = [start + pd.Timedelta(seconds=i * trial_s + check_s * (i // 6)) for i in range(len(rows))]
    watcher.loc[rows, "started_at"] = [t.isoformat() for t in starts]
    watcher.loc[rows, "answered_at"] = [(t + pd.Timedelta(seconds=trial_s)).isoformat() for t in starts]
    assert (starts[-1] + pd.Timedelta(seconds=trial_s) - starts[0]).total_seconds() > 90.0
    table = exclusions(check_responses(watcher, manifest), manifest, study.exclusion).set_index("participant_id")
    assert table.at[person, "reason"] == "speeder"
    assert not table.drop(index=person)["excluded"].any()


@pytest.mark.parametrize("missing", [None, np.nan, "", " \t", "nan", "None"])
def test_a_missing_participant_id_is_refused(frame: pd.DataFrame, manifest: Manifest, missing: object) -> None:
    broken = frame.astype({"participant_id": object})
    broken.loc[7, "participant_id"] = missing
    with pytest.raises(SpineStudyError, match=r"^responses: column participant_id, row 8: "):
        check_responses(broken, manifest)


def test_extra_columns_from_a_newer_survey_are_ignored(frame: pd.DataFrame, manifest: Manifest) -> None:
    extra = frame.assign(attention_check_passed=True, device="desktop", SESSION_ID="abc")
    pd.testing.assert_frame_equal(check_responses(extra, manifest), check_responses(frame, manifest))


@pytest.mark.parametrize(
    ("column", "value", "message"),
    [
        ("gait", "trot", "column gait, row \\d+: 'trot' for clip walk-.*, but the manifest says 'walk'"),
        ("panels", "foot|fixed|stiffness", "the manifest says"),
        (
            "interact_strategy",
            "wolf",
            "column interact_strategy, row \\d+: 'wolf' for clip .*, but its interact_panel shows",
        ),
        ("variant", "x", "column variant, row \\d+: 'x' is not a whole number"),
    ],
)
def test_denormalised_columns_must_agree_with_the_manifest(
    frame: pd.DataFrame, manifest: Manifest, column: str, value: str, message: str
) -> None:
    walk = frame.index[(frame["gait"] == "walk") & (frame["panels"] != "foot|fixed|stiffness")][0]
    broken = frame.astype({column: object})
    broken.loc[walk, column] = value
    with pytest.raises(SpineStudyError, match=message):
        check_responses(broken, manifest)
