"""A study built from outside clips, end to end: its manifest, its review page, a participant in Chromium, the analysis.

The clips are FFmpeg's lavfi test patterns (1 s, two gaits at two frame sizes, one with an audio
track), listed in a clips.csv with a cot each; the study is built once per session, through
`spinestudy stimuli` with `[stimuli] source = "clips"`, and shared by the tests here.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Iterator
from pathlib import Path

import av
import numpy as np
import pytest
from click.testing import CliRunner
from playwright.sync_api import Browser, expect

from analysis.cot import OUTSIDE_CLIPS
from render.design import make_design
from render.source_clips import fitted
from render.stimuli import clip_plans
from render.video import read_frames
from spinestudy.cli import cli
from spinestudy.study import load_study
from survey_app.config import SurveyConfig
from tests.render.lavfi import lavfi_clip
from tests.shared import build_once
from tests.survey import test_browser
from tests.survey.conftest import REPO, Server
from tests.survey.test_browser import answer, answer_check, submit_and_wait, watch_to_end

pytestmark = pytest.mark.slow  # a real build of the stimuli, survey and analysis, shared by the module

STUDY = """
[study]
name = "outside-e2e"
seed = 11
baseline = "fixed"
strategies = ["foot", "time-real"]
real_dog = "foot"
duration_s = 1.0
variants = 2

[gaits.walk]
vx = 0.3

[gaits.trot]
vx = 0.6

[render]
width = 160
height = 120
fps = 10
panel_width = 64
formats = ["webm", "mp4"]

[stimuli]
source = "clips"
clips = "clips"

[survey]
allow_anonymous = true
entry_limit_per_address = 0
min_watch_fraction = 0.5

[survey.endings.completed]
code = "CLIPS-DONE-5"

[survey.attention]
count = 1
positions = [1]

[exclusion]
speeder_fraction = 0.0
"""
PATTERNS = {"fixed": "testsrc", "foot": "testsrc2", "time-real": "rgbtestsrc"}
SIZES = {"walk": (64, 48), "trot": (96, 54)}  # a gait's clips share a size; gaits may differ
COT = {("walk", "fixed"): 2.0, ("walk", "foot"): 1.5, ("walk", "time-real"): 2.5}
COT |= {("trot", "fixed"): 1.8, ("trot", "foot"): 1.2, ("trot", "time-real"): 2.6}


def build(folder: Path) -> Path:
    """The clips, their table and the study file in `folder`, and the stimuli built from them; returns `folder`."""
    rows = ["condition,gait,file,cot"]
    for (gait, condition), cot in COT.items():
        name = f"{gait}/{condition}.mp4"
        lavfi_clip(folder / "clips" / name, 1.2, SIZES[gait], 10, condition == "foot", PATTERNS[condition])
        rows.append(f"{condition},{gait},{name},{cot}")
    (folder / "clips" / "clips.csv").write_text("\n".join(rows) + "\n")
    (folder / "study.toml").write_text(STUDY)
    result = CliRunner().invoke(
        cli, ["stimuli", "--study", str(folder / "study.toml"), "--out", str(folder / "stimuli"), "--workers", "2"]
    )
    assert result.exit_code == 0, result.output
    return folder


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    return build_once(tmp_path_factory, "from-clips-study", build)


def manifest_of(folder: Path) -> dict:
    return json.loads((folder / "stimuli" / "manifest.json").read_text())


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_the_manifest_lists_the_design_with_each_panels_source(built) -> None:
    manifest, study = manifest_of(built), load_study(built / "study.toml")
    assert manifest["source"] == "clips" and manifest["attention"] == []  # no fallen robot: instructed checks
    plans = clip_plans(study, make_design(study))
    entries = [manifest["practice"], *manifest["clips"]]
    assert [(e["clip_id"], e["triad"], e["variant"], tuple(e["panels"])) for e in entries] == [
        (p.clip_id, p.triad, p.clip.variant, p.clip.panels) for p in plans
    ]
    for entry in entries:
        assert [s["file"] for s in entry["sources"]] == [f"{name}.mp4" for name in entry["panels"]]
        for name, source in zip(entry["panels"], entry["sources"], strict=True):
            clip = built / "clips" / entry["gait"] / f"{name}.mp4"
            assert source["sha256"] == sha256(clip)
            assert source["cot"] == COT[entry["gait"], name]
            assert (source["width"], source["height"], source["fps"]) == (*SIZES[entry["gait"]], 10.0)
        for file in entry["files"].values():
            assert sha256(built / "stimuli" / file["file"]) == file["sha256"]
        assert (entry["width"], entry["height"], entry["frames"], entry["duration_s"]) == (192, 120, 10, 1.0)
        assert "runs" not in entry and "visibility" not in entry


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    error = np.mean((a.astype(float) - b.astype(float)) ** 2)
    return float(10 * np.log10(255**2 / max(error, 1e-9)))


def test_each_panel_shows_its_source_clip_scaled_to_cover_and_cropped(built) -> None:
    """Frame k of a triad's panel is the source's frame at k / fps, fitted to 64x120 (lossy twice: > 25 dB)."""
    entry = next(e for e in manifest_of(built)["clips"] if e["gait"] == "trot")
    triad = list(read_frames(built / "stimuli" / entry["files"]["mp4"]["file"]))
    for position, name in enumerate(entry["panels"]):
        source = list(read_frames(built / "clips" / "trot" / f"{name}.mp4"))[:10]
        for shown, original in zip(triad, source, strict=True):
            assert psnr(shown[:, 64 * position : 64 * (position + 1)], fitted(original, 64, 120)) > 25


def test_the_clips_have_no_audio(built) -> None:
    for clip in (built / "stimuli" / "clips").glob("*.mp4"):
        with av.open(str(clip)) as container:
            assert not container.streams.audio


def test_the_review_page_shows_every_triad_with_its_source_files(built) -> None:
    html = (built / "stimuli" / "review" / "index.html").read_text()
    manifest = manifest_of(built)
    for entry in [manifest["practice"], *manifest["clips"]]:
        assert f'id="{entry["triad"]}"' in html
        assert (built / "stimuli" / entry["sheet"]).is_file()
        for source in entry["sources"]:
            assert f"from {source['file']}, SHA-256 {source['sha256'][:16]}" in html
    assert "clips checked: readable, long enough, one frame rate and size per gait" in html
    assert "runs stable" not in html


browser = test_browser.browser  # the fixture: Debian's Chromium, launched as the survey's browser tests launch it


@pytest.fixture(scope="module")
def server(built, tmp_path_factory) -> Iterator[Server]:
    folder = tmp_path_factory.mktemp("from-clips-survey")
    config = SurveyConfig(f"sqlite:///{folder / 'survey.db'}", built / "stimuli", built / "study.toml")
    running = Server(config, workers=1)
    running.start()
    yield running
    running.stop()


@pytest.mark.browser
def test_a_participant_takes_the_from_clips_study_in_chromium(built, server: Server, browser: Browser) -> None:
    """Consent, the practice clip, both triads (one per gait) and an instructed check, each watched to its end."""
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.goto(f"{server.url}/?PROLIFIC_PID=clips1&STUDY_ID=S&SESSION_ID=X")
    page.click("#accept")
    page.wait_for_url("**/instructions")
    page.click("#start-practice")
    expect(page.locator("#progress")).to_have_text("Practice video (not counted)")
    served = set()
    watch_to_end(page)
    answer(page, "L", "R", "L")
    submit_and_wait(page)
    for number in (1, 2, 3):
        expect(page.locator("#progress")).to_have_text(f"Video {number} of 3")
        served.add(page.get_attribute("#trial", "data-clip-id"))
        watch_to_end(page)
        if number == 2:
            answer_check(page)
        else:
            answer(page, "M", "L", "M")
        submit_and_wait(page)
    expect(page.locator("#code")).to_have_text("CLIPS-DONE-5")
    clips = {entry["clip_id"]: entry["gait"] for entry in manifest_of(built)["clips"]}
    assert sorted(clips[c] for c in served if c in clips) == ["trot", "walk"]
    page.close()


@pytest.fixture(scope="module")
def simulated(built, tmp_path_factory) -> str:
    """A database of 24 simulated participants of the from-clips study (the shipped preferences)."""
    database = f"sqlite:///{tmp_path_factory.mktemp('simulated') / 'survey.db'}"
    study = ["--study", str(built / "study.toml")]
    for command in (
        ["survey", "init-db", "--db", database],
        ["survey", "simulate", "--db", database, "--n", "24", "--preferences", str(REPO / "data" / "preferences.toml")]
        + ["--stimuli", str(built / "stimuli"), *study],
    ):
        result = CliRunner().invoke(cli, command)
        assert result.exit_code == 0, result.output
    return database


def analyse(built: Path, database: str, stimuli: Path, out: Path) -> dict:
    command = ["analyse", "--db", database, "--stimuli", str(stimuli), "--study", str(built / "study.toml")]
    result = CliRunner().invoke(cli, [*command, "--out", str(out), "--resamples", "50"])
    assert result.exit_code == 0, result.output
    return json.loads((out / "hypotheses.json").read_text())


def test_the_analysis_scores_the_named_conditions_and_tests_h2_on_the_tables_cot(built, simulated, tmp_path) -> None:
    hypotheses = analyse(built, simulated, built / "stimuli", tmp_path / "report")
    assert hypotheses["H2"]["cot_source"] == OUTSIDE_CLIPS
    used = {(p["gait"], p["strategy"]): p["cot"] for p in hypotheses["H2"]["cot_used"]}
    assert used == COT
    assert hypotheses["H2"]["verdict"] != "not tested"
    assert "(foot)" in hypotheses["H3"]["hypothesis"] and "(fixed)" in hypotheses["H4"]["hypothesis"]
    assert set(hypotheses["H3"]["per_gait"]) >= {"walk", "trot"}
    assert hypotheses["H1"]["verdict"]
    assert (tmp_path / "report" / "report.html").is_file()


def test_without_a_cot_h2_is_not_tested_and_the_report_says_why(built, simulated, tmp_path) -> None:
    stimuli = tmp_path / "stimuli"
    shutil.copytree(built / "stimuli", stimuli)
    manifest = json.loads((stimuli / "manifest.json").read_text())
    for entry in [manifest["practice"], *manifest["clips"]]:
        for source in entry["sources"]:
            source["cot"] = None
    (stimuli / "manifest.json").write_text(json.dumps(manifest))
    hypotheses = analyse(built, simulated, stimuli, tmp_path / "report")
    assert hypotheses["H2"]["verdict"] == "not tested"
    assert "nor a cot in the table of its outside clips (clips.csv)" in hypotheses["H2"]["note"]
    report = (tmp_path / "report" / "report.html").read_text()
    assert "H2 not tested: the outside clips&#39; table (clips.csv) gives no cot for any clip." in report or (
        "H2 not tested: the outside clips' table (clips.csv) gives no cot for any clip." in report
    )


def test_a_changed_clip_remakes_only_the_triads_that_show_it(built, tmp_path) -> None:
    folder = tmp_path / "study"
    shutil.copytree(built, folder, symlinks=True)
    before = manifest_of(folder)
    stamps = {p.name: p.stat().st_mtime_ns for p in (folder / "stimuli" / "clips").glob("*.mp4")}
    lavfi_clip(folder / "clips" / "trot" / "foot.mp4", 1.2, SIZES["trot"], 10, False, "smptebars")
    result = CliRunner().invoke(
        cli, ["stimuli", "--study", str(folder / "study.toml"), "--out", str(folder / "stimuli"), "--workers", "2"]
    )
    assert result.exit_code == 0, result.output
    after = manifest_of(folder)
    remade = {p.name for p in (folder / "stimuli" / "clips").glob("*.mp4") if p.stat().st_mtime_ns != stamps[p.name]}
    assert remade == {f"{e['clip_id']}.mp4" for e in after["clips"] if e["gait"] == "trot"}
    changed = [e for e in after["clips"] if e["gait"] == "trot"]
    assert all(
        e["sources"][e["panels"].index("foot")]["sha256"] == sha256(folder / "clips/trot/foot.mp4") for e in changed
    )
    assert [e["sha256"] for e in after["clips"] if e["gait"] == "walk"] == [
        e["sha256"] for e in before["clips"] if e["gait"] == "walk"
    ]


def test_a_simulated_manifest_has_no_outside_clips_cot(tmp_path) -> None:
    from analysis.cot import cot_of_outside_clips
    from tests.analysis.study_data import make_clips, write_stimuli

    assert cot_of_outside_clips(write_stimuli(tmp_path, make_clips())) == (None, [])
