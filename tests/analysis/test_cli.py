"""`spinestudy analyse` end to end: files written, the report offline, and one-line errors on bad input."""

from __future__ import annotations

import json
import re
import shutil
import sqlite3
from contextlib import closing
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner, Result

from analysis.participants import simulate_responses
from contracts.manifest import Manifest
from contracts.preferences import Preferences
from spinestudy.cli import cli
from tests.analysis.study_data import make_clips, write_stimuli
from tests.survey.conftest import db_url  # noqa: F401  (the survey's SQLite / PostgreSQL fixture)

STUDY = "data/study.toml"
OUTPUTS = {
    "scores.csv",
    "headline.csv",
    "position_bias.csv",
    "exclusions.csv",
    "hypotheses.json",
    "report.html",
    "naturalness.png",
    "pl_utility.png",
    "votes.png",
    "reasons.csv",
    "reason_examples.csv",
}


@pytest.fixture(scope="module")
def export(manifest: Manifest, prefs: Preferences, tmp_path_factory: pytest.TempPathFactory) -> Path:
    frame, _ = simulate_responses(manifest, prefs, 40, np.random.default_rng(8))
    path = tmp_path_factory.mktemp("export") / "responses.csv"
    frame.to_csv(path, index=False)
    return path


@pytest.fixture(scope="module")
def cot_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A hand-made sweep table: three commands per gait, fixed the cheapest, time-real the dearest."""
    cost = {"fixed": 2.0, "time-opt": 2.2, "foot": 2.3, "stiffness": 2.5, "time-real": 3.5}
    rows = []
    for gait, (vx, wz) in {"walk": (0.3, 0.0), "trot": (0.6, 0.0), "turn": (0.3, -0.5)}.items():
        for strategy, c in cost.items():
            for d in (-0.1, 0.0, 0.1):
                cmd = (vx, wz + d) if gait == "turn" else (vx + d, wz)
                rows.append(
                    {
                        "gait": gait,
                        "strategy": strategy,
                        "cmd_vx": round(cmd[0], 3),
                        "cmd_wz": round(cmd[1], 3),
                        "stable": True,
                        "cot": c + d,
                        "cot_legs": c - 0.5,
                        "mean_vx": cmd[0],
                        "mean_wz": cmd[1],
                        "run_dir": f"runs/{gait}-{strategy}-{d}",
                    }
                )
    path = tmp_path_factory.mktemp("cot") / "cot.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def _analyse(*args: str) -> Result:
    return CliRunner().invoke(cli, ["analyse", *args])


@pytest.fixture(scope="module")
def run(export: Path, stimuli: Path, cot_csv: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run") / "out"
    result = _analyse(
        "--responses",
        str(export),
        "--stimuli",
        str(stimuli),
        "--cot",
        str(cot_csv),
        "--study",
        STUDY,
        "--out",
        str(out),
        "--resamples",
        "200",
    )
    assert result.exit_code == 0, result.output
    assert "analysed" in result.output
    return out


def test_every_output_is_written(run: Path) -> None:
    assert {p.name for p in run.iterdir()} == OUTPUTS | {"cot.png", "h2_cot.png"}
    scores = pd.read_csv(run / "scores.csv")
    assert list(scores.columns) == ["gait", "strategy", "metric", "value", "ci_low", "ci_high", "n", "note"]
    assert set(scores["metric"]) == {
        "naturalness",
        "naturalness_paper",
        "best_worst",
        "most_votes",
        "least_votes",
        "sign_test_p",
        "pl_utility",
    }
    assert set(scores["gait"]) == {"walk", "trot", "turn", "all"}
    exclusions = pd.read_csv(run / "exclusions.csv", keep_default_na=False)
    assert len(exclusions) == 40 and exclusions["participant_id"].is_unique
    bias = pd.read_csv(run / "position_bias.csv")
    assert set(bias["panel"]) == {"L", "M", "R"}
    for name in OUTPUTS:
        if name.endswith(".png"):
            assert (run / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_hypotheses_json_is_strict_and_uses_the_cot_at_the_filmed_command(run: Path) -> None:
    h = json.loads((run / "hypotheses.json").read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    assert h["H1"]["original"]["agree"] == 862 and h["H1"]["original"]["trials"] == 882
    walk = h["H2"]["per_gait"]["walk"]
    # the rows at the filmed command (0.3 m/s): the table's base costs, not the ±0.1 neighbours
    assert dict(zip(walk["strategies"], walk["cot"], strict=True)) == {
        "fixed": 2.0,
        "stiffness": 2.5,
        "foot": 2.3,
        "time-real": 3.5,
        "time-opt": 2.2,
    }
    assert walk["smallest_possible_p_two_sided"] == pytest.approx(2 / 120)
    assert "no ordering can reach" in h["H2"]["weakness"]
    assert {h[k]["verdict"] for k in ("H1", "H2", "H3", "H4")} <= {"supported", "not supported", "unclear"}


def test_report_is_one_offline_page(run: Path) -> None:
    page = (run / "report.html").read_text()
    assert not re.search(r"""(src|href)\s*=\s*['"]?(https?:)?//""", page)  # nothing fetched from the network
    images = re.findall(r"<img [^>]*>", page)
    assert len(images) == 5 and all('src="data:image/png;base64,' in img for img in images)  # 3 scores, 2 CoT
    for rule in (
        "same-most-least",
        "not-watched",
        "speeder",
        "missing-timing",
        "position-lining",
        "duplicate-platform-id",
        "failed-attention",
    ):
        assert rule in page
    assert "97.7%" in page and "Method" in page


def test_report_reads_on_a_phone_and_describes_every_figure(run: Path) -> None:
    page = (run / "report.html").read_text()
    assert '<meta name="viewport" content="width=device-width, initial-scale=1">' in page
    assert "max-width: 100%" in page and "overflow-x: auto" in page  # figures shrink, wide tables scroll
    assert page.count('<div class="scroll">') >= page.count("<table")  # every table in a scroller
    alts = re.findall(r'<img [^>]*alt="([^"]*)"', page)
    assert len(alts) == page.count("<img") == 5
    assert all(len(alt) > 60 for alt in alts)
    scores = pd.read_csv(run / "scores.csv")
    best = scores.query("metric == 'naturalness' and gait == 'walk'").sort_values("value").iloc[-1]
    assert f"walk: highest {best['strategy']} {best['value']:+.2f}" in alts[0]


def test_headline_table_is_also_a_csv(run: Path) -> None:
    headline = pd.read_csv(run / "headline.csv")
    scores = pd.read_csv(run / "scores.csv")
    assert list(headline.columns) == [
        "gait",
        "strategy",
        "naturalness",
        "naturalness_ci_low",
        "naturalness_ci_high",
        "naturalness_note",
        "naturalness_rank",
        "naturalness_paper",
        "naturalness_paper_ci_low",
        "naturalness_paper_ci_high",
        "naturalness_paper_note",
        "pl_utility",
        "pl_utility_ci_low",
        "pl_utility_ci_high",
        "pl_utility_note",
        "pl_utility_rank",
        "achieved_power",
        "participants",
    ]
    assert len(headline) == 4 * 5  # three gaits and all, the baseline and four strategies
    cell = headline.set_index(["gait", "strategy"])
    natural = scores.query("metric == 'naturalness'").set_index(["gait", "strategy"])
    for key, row in natural.iterrows():
        assert cell.at[key, "naturalness"] == pytest.approx(row["value"])
        assert cell.at[key, "naturalness_ci_low"] == pytest.approx(row["ci_low"])
    assert (cell.xs("fixed", level="strategy")["naturalness"] == 0).all()
    for _gait, part in headline.groupby("gait"):
        for metric in ("naturalness", "pl_utility"):  # each rank orders the score beside it
            assert sorted(part[f"{metric}_rank"]) == [1, 2, 3, 4, 5]
            assert part.sort_values(f"{metric}_rank")[metric].is_monotonic_decreasing
    assert headline["achieved_power"].dropna().between(0, 1).all()
    page = (run / "report.html").read_text()
    assert "naturalness (headline)" in page and "headline.csv" in page


def test_parquet_export_gives_the_same_scores(export: Path, stimuli: Path, run: Path, tmp_path: Path) -> None:
    parquet = tmp_path / "responses.parquet"
    pd.read_csv(export, keep_default_na=False, dtype={"reason": str}).to_parquet(parquet, index=False)
    result = _analyse(
        "--responses",
        str(parquet),
        "--stimuli",
        str(stimuli),
        "--study",
        STUDY,
        "--out",
        str(tmp_path / "out"),
        "--resamples",
        "200",
    )
    assert result.exit_code == 0, result.output
    a = pd.read_csv(run / "scores.csv")
    b = pd.read_csv(tmp_path / "out" / "scores.csv")
    pd.testing.assert_frame_equal(a, b)


def test_reads_the_survey_database(db_url: str, stimuli: Path, tmp_path: Path) -> None:  # noqa: F811
    prefs = tmp_path / "prefs.toml"
    shutil.copy("data/preferences.toml", prefs)
    made = CliRunner().invoke(
        cli,
        [
            "survey",
            "simulate",
            "--n",
            "12",
            "--preferences",
            str(prefs),
            "--db",
            db_url,
            "--stimuli",
            str(stimuli),
            "--seed",
            "3",
        ],
    )
    assert made.exit_code == 0, made.output
    out = tmp_path / "out"
    result = _analyse(
        "--db", db_url, "--stimuli", str(stimuli), "--study", STUDY, "--out", str(out), "--resamples", "50"
    )
    assert result.exit_code == 0, result.output
    exclusions = pd.read_csv(out / "exclusions.csv")
    assert len(exclusions) == 12


def _bad(tmp_path: Path, frame: pd.DataFrame) -> Path:
    path = tmp_path / "bad.csv"
    frame.to_csv(path, index=False)
    return path


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda f: f.drop(columns=["interact_panel", "panels"]), "bad.csv: lacks column(s) panels, interact_panel"),
        (lambda f: f.iloc[:0], "bad.csv: no answered trials to analyse"),
        (
            lambda f: f.assign(clip_id=f["clip_id"].where(f.index != 3, "walk-nope-v9")),
            "bad.csv: column clip_id, row 4: 'walk-nope-v9' of participant sim-000000 is not a clip in the manifest",
        ),
        (
            lambda f: f.assign(most_natural_panel=f["most_natural_panel"].where(f.index != 0, "X")),
            "bad.csv: column most_natural_panel, row 1: 'X' is not one of 'L', 'M' or 'R'",
        ),
        (lambda f: pd.concat([f, f.iloc[[0]]]), "repeats within the participant; each is answered once"),
        (
            lambda f: f.assign(watched_to_end="maybe"),
            "bad.csv: column watched_to_end, row 1: 'maybe' is not true or false",
        ),
        (
            lambda f: f.assign(answered_at=f["answered_at"].where(f.index != 2, "yesterday")),
            "bad.csv: column answered_at, row 3: 'yesterday' is not an ISO 8601 time",
        ),
        (
            lambda f: f.assign(participant_id=f["participant_id"].where(f.index != 5, "")),
            "bad.csv: column participant_id, row 6: blank; every row must name it",
        ),
        (
            lambda f: f.assign(participant_id=f["participant_id"].where(f.index % 7 != 3, "   ")),
            "bad.csv: column participant_id, row 4: blank; every row must name it",
        ),
        (
            lambda f: f.assign(participant_id=f["participant_id"].where(f.index != 0, "NaN")),
            "bad.csv: column participant_id, row 1: 'NaN' is what a missing value turns into as text, not an id",
        ),
        (
            lambda f: f.assign(gait=f["gait"].where(f.index != 1, "gallop")),
            "bad.csv: column gait, row 2: 'gallop' for clip walk-foot-time-opt-v0, but the manifest says 'walk'",
        ),
        (
            lambda f: f.assign(triad=f["triad"].where(f.index != 1, "walk:foot+foot")),
            "column triad, row 2: 'walk:foot+foot' for clip walk-foot-time-opt-v0, but the manifest says",
        ),
        (
            lambda f: f.assign(variant=f["variant"].where(f.index != 4, f["variant"] + 1)),
            "column variant, row 5: 1 for clip",
        ),
        (lambda f: f.assign(most_natural_strategy=f["least_natural_strategy"]), "its most_natural_panel shows"),
        (
            lambda f: f.assign(platform=f["platform"].where(f.index != 2, "prolific")),
            "column platform, row 3: 'prolific' of participant sim-000000 differs from the participant's earlier rows",
        ),
    ],
)
def test_bad_responses_are_one_line_errors_and_write_nothing(
    export: Path, stimuli: Path, tmp_path: Path, change: object, message: str
) -> None:
    frame = pd.read_csv(export, keep_default_na=False, dtype={"reason": str})
    out = tmp_path / "out"
    result = _analyse(
        "--responses",
        str(_bad(tmp_path, change(frame))),
        "--stimuli",
        str(stimuli),  # type: ignore[operator]
        "--study",
        STUDY,
        "--out",
        str(out),
    )
    assert result.exit_code == 1
    assert message in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([], "give exactly one of --db URL or --responses FILE"),
        (["--db", "sqlite:///x.db", "--responses", "{export}"], "give exactly one of --db URL or --responses FILE"),
        (["--responses", "{tmp}/none.csv"], "responses file not found"),
        (["--responses", "{tmp}/r.json"], "responses file not found"),
        (["--db", "sqlite:///{tmp}/none.db"], "no survey database at"),
        (["--db", "mysql://h/db"], "unsupported database 'mysql'"),
        (["--responses", "{export}", "--cot", "{tmp}/none.csv"], "CoT table not found"),
        (["--responses", "{export}", "--real-dog", "wolf"], "real-dog strategy 'wolf' is not one of the study's"),
        (["--responses", "{export}", "--study", "{tmp}/none.toml"], "study file not found"),
    ],
)
def test_bad_arguments_are_one_line_errors(
    export: Path, stimuli: Path, tmp_path: Path, args: list[str], message: str
) -> None:
    filled = [a.format(export=export, tmp=tmp_path) for a in args]
    study = [] if "--study" in filled else ["--study", STUDY]
    result = _analyse(*filled, "--stimuli", str(stimuli), *study, "--out", str(tmp_path / "out"))
    assert result.exit_code == 1, result.output
    assert message in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_wrong_suffix_and_broken_cot_are_refused(export: Path, stimuli: Path, tmp_path: Path) -> None:
    json_export = tmp_path / "r.json"
    json_export.write_text("{}")
    result = _analyse(
        "--responses", str(json_export), "--stimuli", str(stimuli), "--study", STUDY, "--out", str(tmp_path / "out")
    )
    assert "must be a .csv or .parquet export, not .json" in result.output
    cot = tmp_path / "cot.csv"
    cot.write_text("gait,strategy,cot\nwalk,fixed,2.0\n")
    result = _analyse(
        "--responses",
        str(export),
        "--stimuli",
        str(stimuli),
        "--study",
        STUDY,
        "--cot",
        str(cot),
        "--out",
        str(tmp_path / "out"),
    )
    assert result.exit_code == 1
    assert "CoT table lacks column(s) cmd_vx, cmd_wz, stable" in result.output


def test_missing_manifest_and_all_excluded_are_refused(export: Path, stimuli: Path, tmp_path: Path) -> None:
    result = _analyse(
        "--responses", str(export), "--stimuli", str(tmp_path), "--study", STUDY, "--out", str(tmp_path / "out")
    )
    assert result.exit_code == 1 and "no stimulus manifest" in result.output
    frame = pd.read_csv(export, keep_default_na=False, dtype={"reason": str})
    frame["least_natural_panel"] = frame["most_natural_panel"]
    frame["least_natural_strategy"] = frame["most_natural_strategy"]
    result = _analyse(
        "--responses",
        str(_bad(tmp_path, frame)),
        "--stimuli",
        str(stimuli),
        "--study",
        STUDY,
        "--out",
        str(tmp_path / "out"),
    )
    assert result.exit_code == 1 and "all 40 participants are excluded" in result.output


@pytest.mark.slow
def test_hildebrand_plots_of_the_filmed_runs(export: Path, tmp_path: Path) -> None:
    """A real (short) DART walk run stands behind every walk panel; its footfall plot reaches the report."""
    run_dir = tmp_path / "stimuli" / "runs" / "walk-fixed"
    simulated = CliRunner().invoke(
        cli, ["simulate", "--gait", "walk", "--vx", "0.3", "--duration", "3", "--out", str(run_dir)]
    )
    assert simulated.exit_code == 0, simulated.output
    clips = make_clips()
    for clip in clips:
        if clip["gait"] == "walk":
            clip["runs"] = ["runs/walk-fixed"] * 3
    clips[-1]["runs"] = ["runs/missing"] * 3  # a turn clip whose logs are gone
    stimuli = write_stimuli(tmp_path / "stimuli", clips)
    out = tmp_path / "out"
    result = _analyse(
        "--responses", str(export), "--stimuli", str(stimuli), "--study", STUDY, "--out", str(out), "--resamples", "50"
    )
    assert result.exit_code == 0, result.output
    walk = {f"hildebrand-walk-{s}.png" for s in ("fixed", "foot", "stiffness", "time-opt", "time-real")}
    assert walk <= {p.name for p in out.iterdir()}
    page = (out / "report.html").read_text()
    assert page.count('alt="Hildebrand footfall diagram of the filmed walk run') == 5
    assert "Hildebrand plot for turn/" in page and "is not a run directory" in page


def test_a_database_without_the_survey_is_refused(stimuli: Path, tmp_path: Path) -> None:
    path = tmp_path / "other.db"
    with closing(sqlite3.connect(path)) as conn:
        conn.execute("create table unrelated (x int)")
    result = _analyse(
        "--db", f"sqlite:///{path}", "--stimuli", str(stimuli), "--study", STUDY, "--out", str(tmp_path / "out")
    )
    assert result.exit_code == 1
    assert "holds no survey tables" in result.output and len(result.output.strip().splitlines()) == 1
