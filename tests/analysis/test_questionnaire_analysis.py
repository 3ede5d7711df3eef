"""The reasons, the demographics table and the exploratory questionnaire groups, checked by hand, and written
to the report (escaped) and to their CSVs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.analyse import Results, analyse
from analysis.outputs import write_outputs
from analysis.participants import simulate_questionnaires, simulate_responses
from analysis.questionnaires import demographics_table, read_questionnaires
from analysis.reasons import reason_tables, words
from contracts.manifest import Manifest
from contracts.preferences import Preferences
from contracts.questionnaire import QUESTIONNAIRE_COLUMNS
from spinestudy.errors import SpineStudyError
from spinestudy.study import Study, load_study
from tests.analysis.study_data import TRUE_UTILITIES


@pytest.fixture(scope="module")
def study() -> Study:
    return load_study(Path("data/study.toml"))


def trials(rows: list[tuple[str, str, str, str]]) -> pd.DataFrame:
    return pd.DataFrame(
        rows, columns=["participant_id", "most_natural_strategy", "least_natural_strategy", "reason"]
    ).assign(gait="walk")


def test_the_reasons_are_counted_per_strategy_and_vote_and_their_words_by_hand() -> None:
    frame = trials(
        [
            ("p1", "foot", "fixed", "The foot one moves like a real dog, smooth"),
            ("p2", "foot", "stiffness", "smooth and springy"),
            ("p3", "stiffness", "foot", ""),
            ("p4", "foot", "fixed", "  "),
            ("p5", "fixed", "foot", "It's stiff; the foot robot drags its feet"),
        ]
    )
    summary, examples = reason_tables(frame, ("fixed", "foot", "stiffness"), seed=1)
    by = summary.set_index(["strategy", "vote"])
    assert by.loc[("foot", "most-natural"), ["votes", "reasons"]].tolist() == [3, 2]  # p4's blank is no reason
    assert by.loc[("foot", "most-natural"), "top_words"] == "smooth (2), dog (1), moves (1), real (1), springy (1)"
    assert by.loc[("foot", "least-natural"), ["votes", "reasons", "top_words"]].tolist() == [
        2,
        1,
        "drags (1), feet (1), it's (1), stiff (1)",
    ]
    assert by.loc[("stiffness", "least-natural"), "top_words"] == "smooth (1), springy (1)"
    assert by.loc[("stiffness", "most-natural"), ["votes", "reasons", "top_words"]].tolist() == [1, 0, ""]
    assert set(examples[examples.strategy == "foot"].reason) == {
        "The foot one moves like a real dog, smooth",
        "smooth and springy",
        "It's stiff; the foot robot drags its feet",
    }
    assert words("The time-opt one") == ["time", "opt"]


def test_the_demographics_table_counts_each_answer_by_hand(study: Study) -> None:
    rows = [
        ("p1", "demographics", "age_band", "single", "25-34", np.nan, ""),
        ("p2", "demographics", "age_band", "single", "25-34", np.nan, ""),
        ("p3", "demographics", "age_band", "single", "prefer-not-to-say", np.nan, ""),
        ("p9", "demographics", "age_band", "single", "65 or over", np.nan, ""),  # not analysed
        ("p1", "demographics", "country", "text", " germany", np.nan, ""),
        ("p2", "demographics", "country", "text", "Germany ", np.nan, ""),
        ("p3", "demographics", "country", "text", "Chile", np.nan, ""),
        ("p1", "familiarity", "robot_experience", "likert", "2", 2.0, ""),
        ("p2", "familiarity", "robot_experience", "likert", "5", 5.0, ""),
    ]
    answers = pd.DataFrame(
        [(pid, "prolific", block, "after", "", item, kind, value, number, detail, "2026-12-21T18:00:00Z")
         for pid, block, item, kind, value, number, detail in rows],
        columns=list(QUESTIONNAIRE_COLUMNS),
    )  # fmt: skip
    table = demographics_table(answers, {"p1", "p2", "p3"}, study.survey.questionnaires)
    shown = table[["item", "answer", "participants", "share"]].values.tolist()
    assert shown == [
        ["age_band", "25-34", 2, "67%"],
        ["age_band", "Prefer not to say", 1, "33%"],
        ["country", "Germany", 2, "67%"],
        ["country", "Chile", 1, "33%"],
        ["robot_experience", "2", 1, "50%"],
        ["robot_experience", "5", 1, "50%"],
    ]


@pytest.fixture(scope="module")
def results(manifest: Manifest, study: Study) -> Results:
    prefs = Preferences(utilities=TRUE_UTILITIES, reason_share=0.5)
    frame, truth = simulate_responses(manifest, prefs, 24, np.random.default_rng(4))
    frame.loc[frame.index[0], "reason"] = "<script>alert(1)</script> = the foot one is best"
    answers = simulate_questionnaires(list(truth.participant_id), study, prefs, np.random.default_rng(5))
    return analyse(frame, manifest, study, n_resamples=50, questionnaires=answers)


def test_the_familiarity_groups_are_compared_by_a_rank_test_on_each_participants_naturalness(
    results: Results,
) -> None:
    table = results.familiarity
    assert table is not None and set(table["item"]) >= {"familiarity.dog_owner", "familiarity.robot_experience"}
    one = table[(table["item"] == "familiarity.dog_owner") & (table["strategy"] == "foot")]
    assert one["participants"].sum() <= 24 and one["test"].iloc[0] in ("Mann-Whitney U", "Kruskal-Wallis H")
    assert one["p"].nunique() == 1 and 0 <= one["p"].iloc[0] <= 1


def test_the_report_and_csvs_carry_the_reasons_escaped_and_the_questionnaire_tables(
    results: Results, study: Study, tmp_path: Path
) -> None:
    write_outputs(results, study, tmp_path, notes=[])
    html = (tmp_path / "report.html").read_text(encoding="utf-8")
    assert "The participants&#39; reasons" in html or "The participants' reasons" in html
    assert "Naturalness by questionnaire group (exploratory)" in html and "<h2>Participants</h2>" in html
    assert "<script>alert(1)</script>" not in html
    examples = pd.read_csv(tmp_path / "reason_examples.csv", keep_default_na=False)
    assert list(examples.columns) == ["strategy", "vote", "participant_id", "gait", "reason"]
    assert not examples["reason"].str.startswith("=").any()  # spreadsheet-safe
    assert set(pd.read_csv(tmp_path / "reasons.csv")["vote"]) == {"most-natural", "least-natural"}
    assert {"demographics.csv", "familiarity.csv"} <= {p.name for p in tmp_path.iterdir()}


def test_a_questionnaires_file_without_its_columns_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "q.csv"
    bad.write_text("participant_id,block\np1,demographics\n")
    with pytest.raises(SpineStudyError, match=r"q.csv: the questionnaires table lacks column\(s\) platform, occasion"):
        read_questionnaires(bad)
    numbers = tmp_path / "n.csv"
    frame = pd.DataFrame([["p1", "prolific", "b", "after", "", "age", "number", "34", "x", "", ""]],
                         columns=list(QUESTIONNAIRE_COLUMNS))  # fmt: skip
    frame.to_csv(numbers, index=False)
    with pytest.raises(SpineStudyError, match=r"n.csv: column value_number, row 1: 'x' is not a number"):
        read_questionnaires(numbers)


def test_mann_whitney_is_what_two_groups_get() -> None:
    from scipy import stats

    from analysis.familiarity import _compare

    a, b = pd.Series([0.5, 1.0, 0.0]), pd.Series([-1.0, -0.5])
    assert _compare([a, b])[1:] == pytest.approx(
        (stats.mannwhitneyu(a, b, alternative="two-sided").statistic, stats.mannwhitneyu(a, b).pvalue)
    )
    assert _compare([a, a * 0 + 1])[0] == "Mann-Whitney U"
    assert _compare([pd.Series([1.0]), pd.Series([1.0])])[0] == ""  # no spread: no test
