"""Exclusions follow the study file given to the analysis; CoT is taken at the filmed command."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.analyse import analyse
from analysis.cot import cot_at_commands, read_cot
from analysis.exclusions import exclusions
from analysis.hypotheses import NotTested
from analysis.participants import simulate_responses
from analysis.responses import check_responses
from contracts.manifest import Manifest
from contracts.preferences import Preferences
from spinestudy.errors import SpineStudyError
from spinestudy.study import Study, load_study


@pytest.fixture(scope="module")
def study() -> Study:
    return load_study(Path("data/study.toml"))


@pytest.fixture(scope="module")
def frame(manifest: Manifest) -> tuple[pd.DataFrame, pd.DataFrame]:
    prefs = Preferences(
        utilities={"*": {"fixed": 0.0, "foot": 0.5, "stiffness": -0.5, "time-real": -1.0, "time-opt": 1.0}},
        careless_share=0.3,
        careless_lining_share=0.5,
    )
    return simulate_responses(manifest, prefs, 30, np.random.default_rng(4))


def test_rules_come_from_the_study_file(
    frame: tuple[pd.DataFrame, pd.DataFrame], manifest: Manifest, study: Study
) -> None:
    responses, truth = frame
    checked = check_responses(responses, manifest)
    careless = set(truth.loc[truth["careless"], "participant_id"])
    liners = set(truth.loc[truth["lining_panel"] != "", "participant_id"])
    assert careless > liners > set()
    strict = exclusions(checked, manifest, study.exclusion)
    assert set(strict.loc[strict["excluded"], "participant_id"]) == careless
    # with the paper's rule off only the liners remain excluded, by position-lining alone
    lenient = study.exclusion.model_copy(update={"same_most_least_min_trials": 0})
    table = exclusions(checked, manifest, lenient).set_index("participant_id")
    assert set(table.index[table["excluded"]]) == liners
    assert set(table.loc[list(liners), "reason"]) == {"position-lining"}


def test_failed_attention_checks_in_the_export_exclude(
    frame: tuple[pd.DataFrame, pd.DataFrame], manifest: Manifest, study: Study
) -> None:
    responses, truth = frame
    attentive = truth.loc[~truth["careless"], "participant_id"].iloc[0]
    older = check_responses(responses.drop(columns=["failed_attention_checks"], errors="ignore"), manifest)
    assert not exclusions(older, manifest, study.exclusion).set_index("participant_id").at[attentive, "excluded"]
    marked = responses.assign(failed_attention_checks=np.where(responses["participant_id"] == attentive, 1, 0))
    table = exclusions(check_responses(marked, manifest), manifest, study.exclusion).set_index("participant_id")
    assert table.at[attentive, "reason"] == "failed-attention"  # the survey's rule, from the export's column
    off = study.exclusion.model_copy(update={"failed_attention_checks_min": 0})
    assert (
        not exclusions(check_responses(marked, manifest), manifest, off)
        .set_index("participant_id")
        .at[attentive, "excluded"]
    )


def test_a_duplicate_platform_id_the_survey_recorded_is_kept(
    frame: tuple[pd.DataFrame, pd.DataFrame], manifest: Manifest, study: Study
) -> None:
    responses, truth = frame
    attentive = truth.loc[~truth["careless"], "participant_id"].iloc[0]
    marked = responses.assign(
        exclusion_reason=np.where(
            responses["participant_id"] == attentive, "duplicate-platform-id", responses["exclusion_reason"]
        )
    )
    checked = check_responses(marked, manifest)
    table = exclusions(checked, manifest, study.exclusion).set_index("participant_id")
    assert table.at[attentive, "reason"] == "duplicate-platform-id"
    off = study.exclusion.model_copy(update={"exclude_duplicate_platform_ids": False})
    assert not exclusions(checked, manifest, off).set_index("participant_id").at[attentive, "excluded"]


def test_csv_booleans_are_parsed_and_a_not_watched_clip_excludes(
    frame: tuple[pd.DataFrame, pd.DataFrame], manifest: Manifest, study: Study
) -> None:
    responses, truth = frame
    attentive = truth.loc[~truth["careless"], "participant_id"].iloc[1]
    text = responses.astype({"watched_to_end": str, "completed": str, "excluded": str})
    text.loc[text.index[(text["participant_id"] == attentive)][0], "watched_to_end"] = "False"
    checked = check_responses(text, manifest)
    assert checked["watched_to_end"].dtype == bool
    table = exclusions(checked, manifest, study.exclusion).set_index("participant_id")
    assert table.at[attentive, "reason"] == "not-watched"


def _cot_table(path: Path, rows: list[tuple[str, str, float, float, bool, float]]) -> Path:
    pd.DataFrame(
        [
            {
                "gait": g,
                "strategy": s,
                "cmd_vx": vx,
                "cmd_wz": wz,
                "stable": stable,
                "cot": cot,
                "cot_legs": cot,
                "mean_vx": vx,
                "mean_wz": wz,
                "run_dir": f"runs/{g}-{s}-{vx}",
                "error": "",
            }
            for g, s, vx, wz, stable, cot in rows
        ]
    ).to_csv(path, index=False)
    return path


def test_cot_is_read_at_the_filmed_command_from_stable_runs(tmp_path: Path, study: Study) -> None:
    rows = [
        ("walk", s, 0.3, 0.0, True, c)
        for s, c in {"fixed": 2.0, "stiffness": 2.5, "foot": 2.3, "time-real": 3.5, "time-opt": 2.2}.items()
    ]
    rows += [
        ("walk", "fixed", 0.35, 0.0, True, 9.0),  # another speed: ignored
        ("trot", "fixed", 0.6, 0.0, False, 1.0),  # fell: no CoT
        ("trot", "foot", 0.6, 0.0, True, 2.8),
    ]
    cot = cot_at_commands(read_cot(_cot_table(tmp_path / "cot.csv", rows)), study).set_index(["gait", "strategy"])
    assert cot.loc["walk", "cot"].to_dict() == {
        "fixed": 2.0,
        "stiffness": 2.5,
        "foot": 2.3,
        "time-real": 3.5,
        "time-opt": 2.2,
    }
    assert np.isnan(cot.at[("trot", "fixed"), "cot"]) and cot.at[("trot", "foot"), "cot"] == 2.8
    assert cot.loc["turn", "cot"].isna().all()


def test_h2_tests_only_gaits_with_enough_cot(
    tmp_path: Path, frame: tuple[pd.DataFrame, pd.DataFrame], manifest: Manifest, study: Study
) -> None:
    # walk CoT ordered exactly against the measured naturalness (the most natural the cheapest):
    # rho = tau = 1, and only the identity order reaches it, so one-sided p = 1/120
    scores = analyse(frame[0], manifest, study, n_resamples=50).scores
    natural = scores.query("metric == 'naturalness' and gait == 'walk'").set_index("strategy")["value"].to_dict()
    natural[study.baseline] = 0.0
    ranked = sorted(natural, key=natural.get, reverse=True)
    rows = [("walk", s, 0.3, 0.0, True, 1.0 + i) for i, s in enumerate(ranked)]
    rows += [("trot", "fixed", 0.6, 0.0, True, 2.0), ("trot", "foot", 0.6, 0.0, True, 2.1)]
    cot = read_cot(_cot_table(tmp_path / "cot.csv", rows))
    h2 = analyse(frame[0], manifest, study, cot=cot, n_resamples=50).hypotheses.H2
    walk = h2.per_gait["walk"]
    assert walk.spearman_rho == pytest.approx(1.0) and walk.kendall_tau == pytest.approx(1.0)
    assert walk.spearman_p_one_sided == pytest.approx(1 / 120)
    assert h2.per_gait["trot"] == NotTested("CoT known for 2 strategies at the filmed command; need 3")
    assert h2.verdict == "supported"


def test_cot_values_must_be_numbers(tmp_path: Path) -> None:
    path = tmp_path / "cot.csv"
    pd.DataFrame(
        [
            {
                "gait": "walk",
                "strategy": "fixed",
                "cmd_vx": "fast",
                "cmd_wz": 0,
                "stable": True,
                "cot": 1,
                "cot_legs": 1,
                "mean_vx": 0.3,
                "mean_wz": 0,
                "run_dir": "r",
            }
        ]
    ).to_csv(path, index=False)
    with pytest.raises(SpineStudyError, match="column cmd_vx must be numeric"):
        read_cot(path)


def test_cot_is_taken_from_the_studys_arm(tmp_path: Path, study: Study) -> None:
    walk = {"fixed": 2.0, "stiffness": 2.5, "foot": 2.3, "time-real": 3.5, "time-opt": 2.2}
    rows = [("walk", s, 0.3, 0.0, True, c) for s, c in walk.items()]
    path = _cot_table(tmp_path / "cot.csv", rows)
    table = pd.read_csv(path)
    original = table.assign(arm="original", cot=table["cot"] + 10.0, cot_legs=table["cot_legs"] + 10.0)
    pd.concat([table.assign(arm="none"), original]).to_csv(path, index=False)
    both = read_cot(path)
    assert study.study.arm == "none"
    plain = cot_at_commands(both, study).set_index(["gait", "strategy"])
    assert plain.loc["walk", "cot"].to_dict() == walk
    as_original = study.model_copy(update={"study": study.study.model_copy(update={"arm": "original"})})
    biased = cot_at_commands(both, as_original).set_index(["gait", "strategy"])
    assert biased.loc["walk", "cot"].to_dict() == {s: c + 10.0 for s, c in walk.items()}
    # an arm the sweep did not run is an error naming the arms it has, not a silent NaN table
    only_none = read_cot(_cot_table(tmp_path / "none.csv", rows))  # no arm column: the plain simulator
    assert cot_at_commands(only_none, study).set_index(["gait", "strategy"]).loc["walk", "cot"].to_dict() == walk
    with pytest.raises(SpineStudyError, match=r"no rows for arm 'original'.*its arms: none"):
        cot_at_commands(only_none, as_original)
