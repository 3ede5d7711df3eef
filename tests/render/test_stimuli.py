"""`spinestudy stimuli` end to end on a reduced study: real DART runs, renders, splices and the manifest."""

import hashlib
import json
import re
import shutil
from pathlib import Path

import cv2
import httpx
import numpy as np
import pytest
from click.testing import CliRunner
from sqlalchemy import select

from render.camera import CameraSettings
from render.clip import draw_shot
from render.design import make_design
from render.run_films import film_runs
from render.stimuli import (
    build_from_clips,
    build_stimuli,
    check_clips,
    clip_plans,
    plan_panels,
    run_configs,
    simulate_runs,
    trap_configs,
    trap_plans,
)
from render.video import read_frames
from sim.control.model import load_robot
from sim.runs.runlog import read_run
from spinestudy.cli import cli
from spinestudy.errors import SpineStudyError
from spinestudy.study import load_study
from survey_app.app import create_app
from survey_app.config import SurveyConfig
from survey_app.context import services
from survey_app.models import Participant
from survey_app.store import attention_results
from tests.render.opencv import decode_with_opencv
from tests.render.runlogs import walking_log
from tests.survey.conftest import Visitor, participant_page_data
from tests.videos import codec_of, probe

STUDY = """
[study]
name = "reduced"
seed = 5
baseline = "fixed"
strategies = ["foot", "stiffness"]
duration_s = 1.0
variants = 2

[gaits.stand]
vx = 0.0

[render]
width = 160
height = 120
fps = 10
panel_width = 64
formats = ["webm", "mp4"]

[survey.attention]
count = 1
"""
SURVEY = """
[survey]
allow_anonymous = true
min_watch_fraction = 0.05
entry_limit_per_address = 0
"""
CLIP_FIELDS = {
    "clip_id", "gait", "triad", "variant", "panels", "file", "sha256", "files", "duration_s", "frames", "start_s",
    "width", "height", "fps", "runs", "render", "checks", "visibility", "sheet",
}  # fmt: skip
TOP_FIELDS = {
    "schema", "source", "study", "seed", "baseline", "strategies", "variants", "formats", "render", "review",
    "practice", "clips", "attention", "solo",
}  # fmt: skip
RENDER = {"width": 160, "height": 120, "fps": 10, "panel_width": 64, "robot_look": "meshes", "supersample": 2}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    path = tmp_path_factory.mktemp("study") / "study.toml"
    path.write_text(STUDY)
    return load_study(path)


@pytest.fixture(scope="module")
def built(study, tmp_path_factory):
    out = tmp_path_factory.mktemp("stimuli")
    manifest = build_stimuli(study, out, CameraSettings(), workers=2).to_json()
    return out, manifest


@pytest.mark.slow
def test_the_manifest_has_the_documented_fields_and_every_clip(built) -> None:
    out, manifest = built
    on_disk = json.loads((out / "manifest.json").read_text())
    assert on_disk == manifest
    assert set(manifest) == TOP_FIELDS
    assert (manifest["schema"], manifest["study"], manifest["seed"], manifest["variants"]) == (2, "reduced", 5, 2)
    assert manifest["formats"] == ["webm", "mp4"] and manifest["render"]["camera"]["eye_m"] == [1.68, 1.57, 1.22]
    assert [c["clip_id"] for c in manifest["clips"]] == ["stand-foot-stiffness-v0", "stand-foot-stiffness-v1"]
    for clip in [manifest["practice"], *manifest["clips"]]:
        assert set(clip) == CLIP_FIELDS
        assert (clip["width"], clip["height"], clip["fps"], clip["duration_s"], clip["frames"]) == (
            192,
            120,
            10,
            1.0,
            10,
        )
        assert clip["render"] == RENDER and clip["start_s"] == 0.0
        assert (
            clip["file"] == clip["files"]["webm"]["file"] == f"clips/{clip['clip_id']}.webm"
        )  # schema 1 readers still work
        assert clip["files"]["mp4"]["file"] == f"clips/{clip['clip_id']}.mp4"
        assert (
            clip["checks"]["stable"] and clip["checks"]["panels_in_step"] and clip["checks"]["in_panel_margin_px"] > 0
        )
        for panel, seen in zip(clip["panels"], clip["visibility"], strict=True):
            low, median, high = (seen["robot_px"][k] for k in ("min", "median", "max"))
            assert 0.85 * median <= low <= median <= high <= 1.15 * median and 0.5 * 64 < median < 0.7 * 64
            assert set(seen["spine_px"]) == {"head", "hips"}
            if panel == "fixed":  # the baseline's spine is held straight
                assert seen["spine_px"] == {"head": 0.0, "hips": 0.0}
    assert manifest["practice"]["panels"] == ["fixed"] * 3 and manifest["practice"]["triad"] == "practice"
    v0, v1 = (c["panels"] for c in manifest["clips"])
    assert sorted(v0) == sorted(v1) == ["fixed", "foot", "stiffness"] and v0 != v1


@pytest.mark.slow
def test_the_manifest_hashes_match_its_files(built) -> None:
    out, manifest = built
    for clip in [manifest["practice"], *manifest["clips"]]:
        assert hashlib.sha256((out / clip["file"]).read_bytes()).hexdigest() == clip["sha256"]
        for listed in clip["files"].values():
            assert hashlib.sha256((out / listed["file"]).read_bytes()).hexdigest() == listed["sha256"]


@pytest.mark.slow
def test_both_formats_decode_to_the_same_pictures(built) -> None:
    out, manifest = built
    clip = manifest["clips"][0]
    webm, mp4 = (out / clip["files"][name]["file"] for name in ("webm", "mp4"))
    assert codec_of(webm) == ("vp9", "yuv420p") and codec_of(mp4) == ("h264", "yuv420p")
    data = mp4.read_bytes()
    assert 0 < data.find(b"moov") < data.find(b"mdat")  # faststart: the index comes first
    for path in (webm, mp4):
        assert probe(path).frames == 10 and len(decode_with_opencv(path)) == 10  # PyAV and an independent decoder
    for a, b in zip(read_frames(webm), read_frames(mp4), strict=True):
        assert np.abs(a.astype(int) - b.astype(int)).mean() < 5.0  # two lossy codecs of one picture


@pytest.mark.slow
def test_each_panel_shows_the_run_it_names_as_the_renderer_draws_it(study, built) -> None:
    out, manifest = built
    clip = manifest["clips"][0]
    frames = list(read_frames(out / clip["file"]))
    assert len(frames) == 10
    runs = {(read_run(out / run).meta["gait"], read_run(out / run).meta["strategy"]): out / run for run in clip["runs"]}
    panels = plan_panels(study, runs, CameraSettings())
    for position, (strategy, run) in enumerate(zip(clip["panels"], clip["runs"], strict=True)):
        meta = read_run(out / run).meta
        assert (meta["gait"], meta["strategy"], meta["stable"]) == ("stand", strategy, True)
        drawn = list(
            draw_shot(
                load_robot(), panels["stand", ("stand", strategy)].shot, study.render, CameraSettings(), panel=True
            )
        )
        for index in (0, 9):
            panel = frames[index][:, 64 * position : 64 * (position + 1)].astype(int)
            assert np.abs(panel - drawn[index]).mean() < 4.0


@pytest.mark.slow
def test_the_review_page_lists_every_triad_with_its_sheet_and_clip(built) -> None:
    out, manifest = built
    html = (out / manifest["review"]).read_text()
    rows = re.findall(r'<tr class="triad" id="([^"]+)">', html)
    assert rows == ["practice", "stand:foot+stiffness", "trap-1-stand"]  # one row per triad, the practice clip first
    for clip in [manifest["practice"], *manifest["clips"]]:
        assert ((out / clip["sheet"]).is_file() and f"../{clip['sheet']}" in html) or clip["variant"] > 0
        for listed in clip["files"].values():
            assert f"../{listed['file']}" in html
    sheet = cv2.imread(str(out / manifest["clips"][0]["sheet"]))
    assert sheet.shape == (240, 5 * 384, 3)  # frames at 0, 2.5, 5, 7.5 and 10 s (the last held), 240 px high
    for strategy in ("fixed", "foot", "stiffness"):
        assert f"<td>{strategy}</td>" in html
    assert html.count("✓ runs stable") == 3 and "inside its panel on every frame" in html
    assert (
        "limp (broken, exempt)" in html
        and f"the broken robot is in panel <b>{manifest['attention'][0]['broken_panel']}</b>" in html
    )


def mtimes(folder: Path, pattern: str) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in folder.glob(pattern)}


GODSPEED = """
[survey.questionnaires.godspeed]
title = "Your impression of this robot"
per_strategy = true

[[survey.questionnaires.godspeed.items]]
id = "animacy_dead"
type = "differential"
text = "Dead or alive?"
left = "Dead"
right = "Alive"
scale = "animacy"
"""


@pytest.mark.slow
def test_a_per_strategy_block_films_each_robot_alone_as_its_triads_show_it(built, tmp_path) -> None:
    out, plain = built
    assert plain["solo"] == []  # no block asked per strategy: no single-robot clips
    shutil.copytree(out / "runs", tmp_path / "runs")  # the same runs: this is about the panels
    path = tmp_path / "study.toml"
    path.write_text(STUDY + GODSPEED)
    manifest = build_stimuli(load_study(path), tmp_path, CameraSettings(), workers=1).to_json()
    solo = manifest["solo"]
    assert [c["clip_id"] for c in solo] == ["solo-stand-fixed", "solo-stand-foot", "solo-stand-stiffness"]
    assert [c["clip_id"] for c in manifest["clips"]] == [c["clip_id"] for c in plain["clips"]]
    triad = manifest["clips"][0]
    frames = list(read_frames(tmp_path / triad["file"]))
    for clip in solo:
        (strategy,) = clip["panels"]
        assert (clip["width"], clip["height"], clip["frames"], clip["triad"]) == (64, 120, 10, "solo")
        assert set(clip) == CLIP_FIELDS and clip["runs"] == [triad["runs"][triad["panels"].index(strategy)]]
        alone = list(read_frames(tmp_path / clip["file"]))
        position = triad["panels"].index(strategy)
        for index in (0, 9):  # the triad's panel, pixel for pixel up to the codec
            panel = frames[index][:, 64 * position : 64 * (position + 1)].astype(int)
            assert np.abs(alone[index].astype(int) - panel).mean() < 4.0
    html = (tmp_path / manifest["review"]).read_text()
    assert all(f'<tr class="triad" id="{clip["clip_id"]}">' in html for clip in solo)


@pytest.mark.slow
def test_a_rerun_reuses_the_runs_and_clips(study, built) -> None:
    out, manifest = built
    runs = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/meta.json")}
    assert len(runs) == 4  # the baseline, two strategies and the trap's limp robot
    clips, sheets = mtimes(out / "clips", "*"), mtimes(out / "review" / "sheets", "*")
    assert len(clips) == 4 * 3  # practice, two variants and a trap: webm, mp4 and the record of each
    again = build_stimuli(study, out, CameraSettings(), workers=1).to_json()
    assert {p: p.stat().st_mtime_ns for p in runs} == runs
    assert (
        mtimes(out / "clips", "*") == clips and mtimes(out / "review" / "sheets", "*") == sheets
    )  # nothing made again
    assert again == manifest == json.loads((out / "manifest.json").read_text())
    assert not (out / ".panels").exists()  # the raw panel frames are gone after a build


@pytest.fixture
def copied(built, tmp_path):
    """The built stimuli folder, copied so that a test may change it."""
    out, manifest = built
    shutil.copytree(out, tmp_path / "stimuli")
    return tmp_path / "stimuli", manifest


@pytest.mark.slow
def test_a_damaged_clip_is_made_again_alone(study, copied) -> None:
    out, manifest = copied
    v1 = out / manifest["clips"][1]["files"]["mp4"]["file"]
    v1.write_bytes(b"not the clip the record names")
    before = mtimes(out / "clips", "*.*[a-z4]")
    again = build_stimuli(study, out, CameraSettings(), workers=1).to_json()
    after = mtimes(out / "clips", "*.*[a-z4]")
    changed = sorted(name for name in before if after[name] != before[name])
    assert changed == sorted([v1.name, v1.with_suffix(".webm").name, f"{manifest['clips'][1]['clip_id']}.record.json"])
    assert again == manifest  # the same bytes again: the encoders are deterministic
    assert len(list(read_frames(v1))) == 10


@pytest.mark.slow
def test_a_new_panel_width_or_formats_remake_every_clip(copied, tmp_path) -> None:
    out, _ = copied
    path = tmp_path / "narrow.toml"
    path.write_text(
        STUDY.replace("panel_width = 64", "panel_width = 48").replace('formats = ["webm", "mp4"]', 'formats = ["mp4"]')
    )
    before = mtimes(out / "clips", "*.mp4")
    again = build_stimuli(load_study(path), out, CameraSettings(), workers=2).to_json()
    after = mtimes(out / "clips", "*.mp4")
    assert set(after) == set(before) and all(after[name] != before[name] for name in before)
    assert [(c["width"], c["render"]["panel_width"]) for c in [again["practice"], *again["clips"]]] == [(144, 48)] * 3
    assert again["formats"] == ["mp4"] and all(
        set(c["files"]) == {"mp4"} and c["file"].endswith(".mp4") for c in again["clips"]
    )


@pytest.mark.slow
def test_an_unstable_run_stops_the_build_naming_the_clip_and_the_reason(study, tmp_path) -> None:
    configs = run_configs(study)
    fallen = configs["stand", "foot"]
    walking_log(
        tmp_path / "runs" / fallen.digest(), seconds=1.0, gait="stand", strategy="foot", stable=False, fall_time=None,
        unstable_reason="more than 0.2 m from the commanded path", digest=fallen.digest(),
    )  # fmt: skip
    with pytest.raises(SpineStudyError) as caught:
        build_stimuli(study, tmp_path, CameraSettings(), workers=1)
    message = str(caught.value)
    assert "\n" not in message
    assert re.fullmatch(
        r"clip stand-foot-stiffness-v0: run stand/foot \(.*\) is unstable: "
        r"more than 0.2 m from the commanded path; no clips were made",
        message,
    )
    assert not (tmp_path / "manifest.json").exists() and not (tmp_path / "clips").exists()


@pytest.mark.slow
def test_a_camera_that_loses_the_robot_stops_the_build_before_anything_is_drawn(study, copied) -> None:
    out, _ = copied
    shutil.rmtree(out / "clips")
    (out / "manifest.json").unlink()
    away = CameraSettings(look_at_offset_m=(0.0, 0.0, 1.2))  # looks over the robot: it drops out of the bottom
    with pytest.raises(SpineStudyError) as caught:
        build_stimuli(study, out, away, workers=1)
    assert re.fullmatch(
        r"clip practice: the robot in the left panel \(fixed\) leaves its panel at t = [0-9.]+ s: "
        r"[0-9.]+ px past the bottom edge; no clips were made",
        str(caught.value),
    )
    assert not (out / "clips").exists() and not (out / "manifest.json").exists()


def build_error(study, out: Path, camera: CameraSettings | None = None) -> str:
    """The one line a build that must stop says."""
    with pytest.raises(SpineStudyError) as caught:
        build_stimuli(study, out, camera or CameraSettings(), workers=1)
    return str(caught.value)


@pytest.mark.slow
def test_a_robot_too_small_on_screen_stops_the_build_naming_clip_panel_and_time(study, copied) -> None:
    out, _ = copied
    shutil.rmtree(out / "clips")
    (out / "manifest.json").unlink()
    strict = study.model_copy(update={"render": study.render.model_copy(update={"min_robot_px": 60})})
    assert re.fullmatch(
        r"clip practice: the robot in the left panel \(fixed\) is [0-9.]+ px long at t = [0-9.]+ s, "
        r"under \[render\] min_robot_px = 60; no clips were made",
        build_error(strict, out),
    )
    assert not (out / "clips").exists() and not (out / "manifest.json").exists()
    still = study.model_copy(update={"render": study.render.model_copy(update={"min_spine_px": 1000.0})})
    with pytest.raises(SpineStudyError, match=r"^clip stand-foot-stiffness-v0: the robot in the \w+ panel \(\w+\) "):
        build_stimuli(still, out, CameraSettings(), workers=1)  # the practice clip shows the baseline: exempt


@pytest.mark.slow
def test_the_trap_is_filmed_from_the_camera_path_of_its_neighbours(study, built) -> None:
    out, manifest = built
    (trap,) = manifest["attention"]
    runs = {(read_run(out / run).meta["gait"], read_run(out / run).meta["strategy"]): out / run for run in trap["runs"]}
    (plan,) = trap_plans(study)
    panels = plan_panels(study, runs, CameraSettings(), [plan])
    shots = [panels[key].shot for key in plan.panel_keys]
    broken = "LMR".index(trap["broken_panel"])
    for position, shot in enumerate(shots):
        if position != broken:
            np.testing.assert_array_equal(shot.eye, shots[broken].eye)
            np.testing.assert_array_equal(shot.targets, shots[broken].targets)
            np.testing.assert_array_equal(shot.fov_deg, shots[broken].fov_deg)
    first = next(iter(read_frames(out / trap["file"]))).astype(int)  # before the fall: the same robot, the same view
    panels_at_start = [first[:, 64 * i : 64 * (i + 1)] for i in range(3)]
    normal = [i for i in range(3) if i != broken]
    assert np.abs(panels_at_start[broken] - panels_at_start[normal[0]]).mean() < 2.0


@pytest.mark.slow
def test_stimuli_on_a_dask_cluster_write_the_same_manifest_byte_for_byte(study, built, tmp_path) -> None:
    from distributed import LocalCluster

    out, _ = built
    shutil.copytree(out / "runs", tmp_path / "runs")  # the same runs: this is about rendering and encoding
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        build_stimuli(study, tmp_path, CameraSettings(), scheduler=cluster.scheduler_address)
    assert (tmp_path / "manifest.json").read_bytes() == (out / "manifest.json").read_bytes()
    assert len(list((tmp_path / "clips").glob("*.mp4"))) == 4


@pytest.mark.slow
def test_the_first_run_says_once_that_the_controller_compiles(study, copied, monkeypatch) -> None:
    out, _ = copied
    plans = clip_plans(study, make_design(study)) + trap_plans(study)
    said: list[str] = []
    monkeypatch.setattr("render.stimuli.controller_compiled", lambda: False)
    simulate_runs(study, plans, out, None, 1, said.append)
    assert said == []  # every run cached: nothing compiles
    shutil.rmtree(out / "runs" / run_configs(study)["stand", "fixed"].digest())
    simulate_runs(study, plans, out, None, 1, said.append)
    assert said == ["compiling the controller (first run only)…"]


def test_a_panel_key_changes_with_the_render_code(study, tmp_path, monkeypatch) -> None:
    runs = {("stand", "fixed"): walking_log(tmp_path / "run", seconds=0.5, vx=0.0)}
    before = plan_panels(study, runs, CameraSettings())["stand", ("stand", "fixed")].key
    assert plan_panels(study, runs, CameraSettings())["stand", ("stand", "fixed")].key == before
    monkeypatch.setattr("render.stimuli.render_source_digest", lambda: "another render code")
    assert plan_panels(study, runs, CameraSettings())["stand", ("stand", "fixed")].key != before


def test_bad_stimuli_input_is_one_clear_error(tmp_path) -> None:
    missing = CliRunner().invoke(cli, ["stimuli", "--study", str(tmp_path / "none.toml"), "--out", str(tmp_path / "s")])
    assert missing.exit_code == 1 and "study file not found" in missing.output
    study = tmp_path / "study.toml"
    study.write_text(STUDY)
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = CliRunner().invoke(cli, ["stimuli", "--study", str(study), "--out", str(blocker / "stimuli")])
    assert result.exit_code == 1 and "is not a directory" in result.output
    assert "Traceback" not in result.output


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('strategies = ["foot", "stiffness"]', 'strategies = ["foot", "bogus"]', "unknown strategy 'bogus'"),
        ("[gaits.stand]", "[gaits.gallop]", "gallop"),
        ("[gaits.stand]", "[gaits.limp]", "name 'limp', the attention checks' robot with its controller switched off"),
    ],
)
def test_a_study_naming_what_sim_cannot_run_fails_before_anything_is_written(tmp_path, old, new, message) -> None:
    study = tmp_path / "study.toml"
    study.write_text(STUDY.replace(old, new))
    out = tmp_path / "stimuli"
    result = CliRunner().invoke(cli, ["stimuli", "--study", str(study), "--out", str(out)])
    assert result.exit_code == 1
    assert message in result.output and "Traceback" not in result.output
    assert not out.exists()


@pytest.mark.slow
def test_the_trap_shows_a_real_run_in_which_the_robot_fell_and_lies_still(built) -> None:
    out, manifest = built
    (trap,) = manifest["attention"]
    assert set(trap) == CLIP_FIELDS | {"broken_panel"} and trap["triad"] == "attention"
    assert (trap["frames"], trap["start_s"], trap["width"]) == (10, 0.0, 192)
    broken = "LMR".index(trap["broken_panel"])
    assert trap["panels"][broken] == "limp" and sorted(trap["panels"]) == ["fixed", "foot", "limp"]
    run = read_run(out / trap["runs"][broken])
    assert (run.meta["gait"], run.meta["stable"], run.meta["unstable_reason"]) == ("limp", False, "fell")
    assert run.meta["fall_time"] < 0.5 and run.meta["rows"] == 200  # DART went on after the fall, to the end
    lying = run.timeseries[run.timeseries["t"] >= 0.5][["base_x", "base_y", "base_z"]].to_numpy()
    assert np.ptp(lying, axis=0).max() < 0.005 and lying[:, 2].max() < 0.2  # down and still
    for position, path in enumerate(trap["runs"]):
        if position != broken:
            assert read_run(out / path).meta["stable"]
    last = next(iter(reversed(list(read_frames(out / trap["file"])))))
    panels = [last[:, 64 * i : 64 * (i + 1)].astype(int) for i in range(3)]
    normal = [i for i in range(3) if i != broken]
    assert np.abs(panels[broken] - panels[normal[0]]).mean() > 3 * np.abs(panels[normal[1]] - panels[normal[0]]).mean()


@pytest.mark.slow
def test_a_trap_whose_robot_does_not_fall_stops_the_build(study, tmp_path) -> None:
    limp = trap_configs(study, trap_plans(study))["limp", "fixed"]
    walking_log(
        tmp_path / "runs" / limp.digest(), seconds=1.0, gait="limp", strategy="fixed", stable=True, fall_time=None,
        digest=limp.digest(),
    )  # fmt: skip
    assert re.fullmatch(
        r"clip trap-1-stand: run limp/fixed \(.*\) did not fall: an attention check's broken robot must collapse "
        r"and lie still; no clips were made",
        build_error(study, tmp_path),
    )


@pytest.mark.slow
def test_the_survey_serves_the_rendered_trap_as_an_attention_check(copied, tmp_path) -> None:
    out, manifest = copied
    (trap,) = manifest["attention"]
    broken = trap["broken_panel"]
    other = next(panel for panel in "LMR" if panel != broken)
    study = tmp_path / "survey.toml"
    study.write_text(STUDY.replace("count = 1", "count = 1\nfail_limit = 1") + SURVEY)
    app = create_app(SurveyConfig(f"sqlite:///{tmp_path / 'survey.db'}", out, study))
    try:
        for pid, least in (("attentive", broken), ("careless", other)):
            me = Visitor(
                httpx.Client(transport=httpx.WSGITransport(app=app), base_url="http://testserver"), retry_for_s=0
            )
            me.start(pid)
            seen = []
            while (page := me.request("GET", "/trial")).url.path == "/trial":
                data = participant_page_data(page.text)
                seen.append((data["clip-id"], data.get("check")))
                if data.get("check") == "trap":
                    assert "has fallen over or does not move" in page.text
                    most = next(panel for panel in "LMR" if panel not in (least, broken))
                    assert me.answer(most=most, least=least, interact=most).status_code == 200
                else:
                    assert me.answer(most="L", least="R").status_code == 200
            assert (trap["clip_id"], "trap") in seen
            if pid == "attentive":
                assert len(seen) == 2  # the variant's one triad and the trap
            else:
                assert seen[-1] == (trap["clip_id"], "trap")  # fail_limit 1: the failed check ends the study
            assert page.url.path == ("/complete" if pid == "attentive" else "/failed-attention"), page.url
        with services(app).sessions() as session:
            ids = {p.participant_key: p.id for p in session.scalars(select(Participant))}
            results = attention_results(session)
        assert results[ids["attentive"]] == (1, 0) and results[ids["careless"]] == (1, 1)
    finally:
        services(app).engine.dispose()


@pytest.mark.slow
def test_every_robot_of_the_shipped_study_stays_inside_its_panel_with_the_default_camera(shipped_runs) -> None:
    """The shipped study's real runs (10 s, every gait and strategy, the traps' too) against the default
    camera: a controller change that pushes a robot out of its panel, or the zoom that lets its projected
    length stray beyond +-15 % of its median or under 40 % of the panel's width, fails here, not in a
    researcher's first `make run`. The runs are the session's `shipped_runs`, by digest: the same configs."""
    study = load_study()  # data/study.toml
    plans = clip_plans(study, make_design(study)) + trap_plans(study)
    runs, _ = simulate_runs(study, plans, shipped_runs, None, 2)
    panels = plan_panels(study, runs, CameraSettings(), plans)
    check_clips(plans, panels, study)
    margins = {  # the traps' broken robot, filmed from a gait's camera path, is exempt
        gait: min(p.fit.margin_px for (filmed, run), p in panels.items() if filmed == run[0] == gait)
        for gait in study.gaits
    }
    assert all(margin >= 5.0 for margin in margins.values()), margins
    width = study.render.panel_width
    # the largest triad the trial page shows at its native size on a 1280x720 window (docs/render.md)
    assert 3 * width >= 900 and study.render.height >= 540
    for (_, run), panel in panels.items():
        if run[0] != "limp":  # the traps' broken robot lies where it fell while the camera moves on
            low, median, high = panel.legibility.length_px
            assert 0.85 * median <= low and high <= 1.15 * median, (run, panel.legibility.length_px)
            assert low >= 0.4 * width and low >= study.render.min_robot_px, (run, low)


@pytest.mark.slow
def test_a_from_clips_study_of_films_of_the_same_runs_gives_the_same_design(study, built, tmp_path) -> None:
    """film-runs films the cached runs whole into MP4s; built from those, the study has the simulated one's clips,
    panels, variants and sizes, and each panel shows what the simulated panel shows (its central crop)."""
    out, simulated = built
    clips = tmp_path / "clips"
    shutil.copytree(out / "runs", clips / "runs")  # the same runs: film-runs finds them by their digests
    table = film_runs(study, clips, CameraSettings(), workers=2)
    assert table.read_text().splitlines() == [
        "condition,gait,file,cot", "fixed,stand,stand-fixed.mp4,", "foot,stand,stand-foot.mp4,",
        "stiffness,stand,stand-stiffness.mp4,",
    ]  # fmt: skip
    outside = build_from_clips(study, clips, tmp_path / "stimuli", workers=2).to_json()
    shown = ("clip_id", "gait", "triad", "variant", "panels", "frames", "width", "height", "fps", "duration_s")
    entries = [{k: e[k] for k in shown} for e in (simulated["practice"], *simulated["clips"])]
    assert [{k: e[k] for k in shown} for e in (outside["practice"], *outside["clips"])] == entries
    assert (outside["seed"], outside["variants"], outside["baseline"]) == (study.seed, study.variants, study.baseline)
    for mine, theirs in zip(outside["clips"], simulated["clips"], strict=True):
        pairs = zip(
            read_frames(tmp_path / "stimuli" / mine["files"]["mp4"]["file"]),
            read_frames(out / theirs["files"]["mp4"]["file"]),
            strict=True,
        )
        for a, b in pairs:
            error = np.mean((a.astype(float) - b.astype(float)) ** 2)
            assert 10 * np.log10(255**2 / error) > 28
