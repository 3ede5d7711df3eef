"""Any export the survey can produce is analysable: Hypothesis draws random legal ones.

Legal means what the survey accepts and exports: participants who answered any
subset of their variant's clips in any order, any panel for each question
(most == least included, as the "warn" policy allows once confirmed), clips
watched or not, timestamps blank where the survey never stamped one, and any
exclusion rules the study file may set. The analysis must never crash on
them; the only refusal allowed is the clear one when every participant is
excluded. Every score on the [−1, 1] scales stays in [−1, 1], CIs included.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from analysis.analyse import analyse
from analysis.participants import simulate_responses
from contracts.manifest import PANELS, Manifest
from contracts.preferences import Preferences
from contracts.responses import RESPONSE_COLUMNS
from spinestudy.cli import cli
from spinestudy.errors import SpineStudyError
from spinestudy.study import ExclusionRules, Study, load_study
from tests.analysis.study_data import TRUE_UTILITIES

BOUNDED = ("naturalness", "naturalness_paper", "best_worst")
START = pd.Timestamp("2026-02-01T10:00:00Z")


@pytest.fixture(scope="module")
def study() -> Study:
    return load_study(Path("data/study.toml"))


@st.composite
def exports(draw: st.DrawFn, manifest: Manifest) -> pd.DataFrame:
    rows = []
    for person in range(draw(st.integers(1, 5))):
        variant = draw(st.integers(0, manifest.variants - 1))
        clips = manifest.clips_for_variant(variant)
        shown = draw(st.lists(st.sampled_from(clips), min_size=1, max_size=len(clips), unique_by=lambda c: c.clip_id))
        platform = draw(st.sampled_from(["anonymous", "prolific"]))
        recorded = draw(st.sampled_from(["", "duplicate-platform-id"]))
        clock = START + pd.Timedelta(hours=person)
        for index, clip in enumerate(shown):
            most, least, interact = (draw(st.sampled_from(PANELS)) for _ in range(3))
            took = draw(st.floats(0.5, 60.0))
            started, clock = clock, clock + pd.Timedelta(seconds=took)
            stamp = draw(st.sampled_from(["both", "both", "both", "no start", "no answer"]))
            rows.append(
                {
                    "participant_id": f"p{person}",
                    "platform": platform,
                    "clip_id": clip.clip_id,
                    "gait": clip.gait,
                    "triad": clip.triad,
                    "trial_index": index,
                    "variant": variant,
                    "panels": "|".join(clip.panels),
                    "most_natural_panel": most,
                    "least_natural_panel": least,
                    "interact_panel": interact,
                    "most_natural_strategy": clip.panels[PANELS.index(most)],
                    "least_natural_strategy": clip.panels[PANELS.index(least)],
                    "interact_strategy": clip.panels[PANELS.index(interact)],
                    "reason": draw(st.sampled_from(["", "smooth", '😀 wie ein Hund, "really"'])),
                    "watched_to_end": draw(st.booleans()),
                    "replays": draw(st.integers(0, 3)),
                    "answer_latency_s": draw(st.sampled_from([float("nan"), 1.5])),
                    "started_at": "" if stamp == "no start" else started.isoformat(),
                    "answered_at": "" if stamp == "no answer" else clock.isoformat(),
                    "completed": len(shown) == len(clips),
                    "excluded": bool(recorded),
                    "exclusion_reason": recorded,
                }
            )
    return pd.DataFrame(rows, columns=list(RESPONSE_COLUMNS))


rules = st.builds(
    ExclusionRules,
    same_most_least_min_trials=st.sampled_from([0, 1, 3, 50]),
    require_watched_to_end=st.booleans(),
    speeder_fraction=st.sampled_from([0.0, 0.5]),
    position_lining_share=st.sampled_from([0.0, 0.9]),
    exclude_duplicate_platform_ids=st.booleans(),
)


def test_random_legal_exports_never_crash_and_scores_stay_in_range(manifest: Manifest, study: Study) -> None:
    @settings(max_examples=70, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(frame=exports(manifest), exclusion=rules)
    def check(frame: pd.DataFrame, exclusion: ExclusionRules) -> None:
        try:
            results = analyse(frame, manifest, study.model_copy(update={"exclusion": exclusion}), n_resamples=20)
        except SpineStudyError as err:
            assert "participants are excluded (" in str(err) and "); nothing left to analyse" in str(err)
            return
        scores = results.scores
        bounded = scores[scores["metric"].isin(BOUNDED)][["value", "ci_low", "ci_high"]].to_numpy()
        finite = bounded[np.isfinite(bounded)]
        assert ((finite >= -1) & (finite <= 1)).all()
        natural = scores.query("metric == 'naturalness'")
        assert (natural["value"].isna() == (natural["n"] == 0)).all()  # NaN only where nobody saw the strategy
        shares = results.position_bias.query("metric != 'pl_utility'")[["value", "ci_low", "ci_high"]].to_numpy()
        assert ((shares[np.isfinite(shares)] >= 0) & (shares[np.isfinite(shares)] <= 1)).all()

    check()


def test_random_legal_exports_make_a_whole_report(manifest: Manifest, stimuli: Path, tmp_path: Path) -> None:
    """The CLI end to end (tables, plots, report) on a few of them: exit 0 or one clear line, never a traceback."""

    @settings(
        max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture]
    )
    @given(frame=exports(manifest))
    def check(frame: pd.DataFrame) -> None:
        path = tmp_path / "responses.csv"
        frame.to_csv(path, index=False)
        out = tmp_path / "out"
        result = CliRunner().invoke(
            cli,
            [
                "analyse",
                "--responses",
                str(path),
                "--stimuli",
                str(stimuli),
                "--study",
                "data/study.toml",
                "--out",
                str(out),
                "--resamples",
                "20",
            ],
        )
        if result.exit_code:
            assert "participants are excluded" in result.output, result.output
        else:
            assert (out / "report.html").is_file()

    check()


@pytest.mark.parametrize("panel", PANELS)
def test_one_kept_most_equals_least_trial_in_any_panel(manifest: Manifest, study: Study, panel: str) -> None:
    """The held-out crash: a kept trial with most == least (allowed under "warn") reached a middle panel 3."""
    frame, _ = simulate_responses(manifest, Preferences(utilities=TRUE_UTILITIES), 9, np.random.default_rng(5))
    row = frame.index[0]
    clip = next(c for c in manifest.clips if c.clip_id == frame.at[row, "clip_id"])
    strategy = clip.panels[PANELS.index(panel)]
    frame.loc[row, ["most_natural_panel", "least_natural_panel"]] = panel
    frame.loc[row, ["most_natural_strategy", "least_natural_strategy"]] = strategy
    results = analyse(frame, manifest, study, n_resamples=50)  # one such trial is below the rule's 3
    assert not results.exclusions["excluded"].any()
    pl = results.scores.query("metric == 'pl_utility'")
    assert pl["value"].notna().all() and pl["n"].isin([9 * 6 - 1, 9 * 18 - 1, 9 * 6]).all()
