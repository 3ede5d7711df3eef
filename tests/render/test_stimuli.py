"""`spinestudy stimuli` end to end on a reduced study: real DART runs, renders, splices and the manifest."""

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from render.camera import CameraSettings
from render.splice import central_crop
from render.stimuli import build_stimuli, run_configs
from render.video import read_frames
from sim.runlog import read_run
from spinestudy.cli import cli
from spinestudy.errors import SpineStudyError
from spinestudy.study import load_study
from tests.render.runlogs import walking_log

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
"""
CLIP_FIELDS = {
    "clip_id", "gait", "triad", "variant", "panels", "file", "sha256",
    "duration_s", "width", "height", "fps", "runs", "render",
}  # fmt: skip
TOP_FIELDS = {"schema", "study", "seed", "baseline", "strategies", "variants", "render", "practice", "clips"}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    path = tmp_path_factory.mktemp("study") / "study.toml"
    path.write_text(STUDY)
    return load_study(path)


@pytest.fixture(scope="module")
def built(study, tmp_path_factory):
    out = tmp_path_factory.mktemp("stimuli")
    manifest = build_stimuli(study, out, CameraSettings(), workers=2)
    return out, manifest


@pytest.mark.slow
def test_the_manifest_has_the_documented_fields_and_every_clip(built) -> None:
    out, manifest = built
    on_disk = json.loads((out / "manifest.json").read_text())
    assert on_disk == manifest
    assert set(manifest) == TOP_FIELDS
    assert (manifest["schema"], manifest["study"], manifest["seed"], manifest["variants"]) == (1, "reduced", 5, 2)
    assert manifest["render"]["camera"]["eye"] == [1.68, 1.57, 1.22]
    assert [c["clip_id"] for c in manifest["clips"]] == ["stand-foot-stiffness-v0", "stand-foot-stiffness-v1"]
    for clip in [manifest["practice"], *manifest["clips"]]:
        assert set(clip) == CLIP_FIELDS
        assert (clip["width"], clip["height"], clip["fps"], clip["duration_s"]) == (192, 120, 10, 1.0)
        assert clip["render"] == {"width": 160, "height": 120, "fps": 10, "panel_width": 64}
    assert manifest["practice"]["panels"] == ["fixed"] * 3 and manifest["practice"]["triad"] == "practice"
    v0, v1 = (c["panels"] for c in manifest["clips"])
    assert sorted(v0) == sorted(v1) == ["fixed", "foot", "stiffness"] and v0 != v1


@pytest.mark.slow
def test_the_manifest_hashes_match_its_files(built) -> None:
    out, manifest = built
    for clip in [manifest["practice"], *manifest["clips"]]:
        assert hashlib.sha256((out / clip["file"]).read_bytes()).hexdigest() == clip["sha256"]


@pytest.mark.slow
def test_each_panel_comes_from_the_run_it_names(built) -> None:
    out, manifest = built
    masters = {p.name.split("-")[1]: p for p in (out / "masters").glob("*.webm")}
    clip = manifest["clips"][0]
    frames = list(read_frames(out / clip["file"]))
    assert len(frames) == 10
    for position, (strategy, run) in enumerate(zip(clip["panels"], clip["runs"])):
        meta = read_run(out / run).meta
        assert (meta["gait"], meta["strategy"], meta["stable"]) == ("stand", strategy, True)
        source = list(read_frames(masters[strategy]))
        for index in (0, 9):
            panel = frames[index][:, 64 * position : 64 * (position + 1)].astype(int)
            assert np.abs(panel - central_crop(source[index], 64)).mean() < 4.0


def mtimes(folder: Path, pattern: str) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in folder.glob(pattern)}


@pytest.mark.slow
def test_a_rerun_reuses_the_runs_renders_and_clips(study, built) -> None:
    out, manifest = built
    stamps = {p: p.stat().st_mtime_ns for p in [*(out / "runs").glob("*/meta.json"), *(out / "masters").glob("*")]}
    assert len(stamps) == 3 + 3
    clips = mtimes(out / "clips", "*")
    assert len(clips) == 2 * 3  # practice and two variants, each with its splice record
    again = build_stimuli(study, out, CameraSettings(), workers=1)
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    assert mtimes(out / "clips", "*") == clips  # nothing spliced again
    assert again == manifest == json.loads((out / "manifest.json").read_text())


@pytest.fixture
def copied(built, tmp_path):
    """The built stimuli folder, copied so that a test may change it."""
    out, manifest = built
    shutil.copytree(out, tmp_path / "stimuli")
    return tmp_path / "stimuli", manifest


@pytest.mark.slow
def test_a_changed_master_or_clip_resplices_only_the_clips_made_from_it(study, copied) -> None:
    out, manifest = copied
    masters = {p.name.split("-")[1]: p for p in (out / "masters").glob("*.webm")}
    masters["foot"].write_bytes(masters["stiffness"].read_bytes())  # same name, other content
    before = mtimes(out / "clips", "*.webm")
    again = build_stimuli(study, out, CameraSettings(), workers=1)
    after = mtimes(out / "clips", "*.webm")
    changed = sorted(name for name in before if after[name] != before[name])
    assert changed == sorted(f"{c['clip_id']}.webm" for c in manifest["clips"])
    assert again["practice"] == manifest["practice"]  # fixed only: not made from the foot master
    v1 = out / again["clips"][1]["file"]
    v1.write_bytes(b"not the clip the record names")
    before = after
    again = build_stimuli(study, out, CameraSettings(), workers=1)
    after = mtimes(out / "clips", "*.webm")
    assert [name for name in before if after[name] != before[name]] == [v1.name]
    assert hashlib.sha256(v1.read_bytes()).hexdigest() == again["clips"][1]["sha256"]
    assert len(list(read_frames(v1))) == 10


@pytest.mark.slow
def test_a_new_panel_width_resplices_every_clip(copied, tmp_path) -> None:
    out, manifest = copied
    path = tmp_path / "narrow.toml"
    path.write_text(STUDY.replace("panel_width = 64", "panel_width = 32"))
    before = mtimes(out / "clips", "*.webm")
    again = build_stimuli(load_study(path), out, CameraSettings(), workers=2)
    after = mtimes(out / "clips", "*.webm")
    assert set(after) == set(before) and all(after[name] != before[name] for name in before)
    assert [(c["width"], c["render"]["panel_width"]) for c in [again["practice"], *again["clips"]]] == [(96, 32)] * 3


@pytest.mark.slow
def test_an_unstable_run_stops_the_pipeline_naming_it(study, tmp_path) -> None:
    configs = run_configs(study)
    fallen = configs["stand", "foot"]
    walking_log(
        tmp_path / "runs" / fallen.digest(), seconds=0.4, gait="stand", strategy="foot",
        stable=False, fall_time=0.4, fall_reason="body touched the ground", digest=fallen.digest(),
    )  # fmt: skip
    with pytest.raises(SpineStudyError, match=r"run stand/foot \(.*\) is unstable: the robot fell at t = 0.4 s"):
        build_stimuli(study, tmp_path, CameraSettings(), workers=1)
    assert not (tmp_path / "manifest.json").exists()
    assert not (tmp_path / "clips").exists()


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
