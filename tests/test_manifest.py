"""The stimulus manifest's one model: what render writes is what the readers read, and a bad file is one line."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from contracts.manifest import ClipEntry, FileEntry, ManifestFile, load_manifest, read_manifest
from spinestudy.errors import SpineStudyError
from tests.analysis.study_data import make_clips, write_stimuli

# docs/stimulus-manifest.md: the top-level fields in the order render writes them
TOP_LEVEL = (
    "schema", "source", "study", "seed", "baseline", "strategies", "variants", "formats", "render", "review",
    "practice", "clips", "attention", "solo",
)  # fmt: skip


def entry(clip_id: str, triad: str, variant: int, panels: tuple[str, ...], **more: Any) -> ClipEntry:
    files = {"mp4": FileEntry(file=f"clips/{clip_id}.mp4", sha256="a" * 64, codec="h264")}
    return ClipEntry(
        clip_id=clip_id,
        gait="walk",
        triad=triad,
        variant=variant,
        panels=panels,
        file=files["mp4"].file,
        sha256="a" * 64,
        files=files,
        duration_s=10.0,
        frames=300,
        start_s=0.0,
        width=1284,
        height=720,
        fps=30,
        sheet=f"review/sheets/{clip_id}.jpg",
        **more,
    )


def written(root: Path) -> ManifestFile:
    """A small simulated study's manifest as render builds it, written with empty clip files beside it."""
    seen = {
        "visibility": [
            None,
            {"robot_px": {"min": 1.0, "median": 2.0, "max": 3.0}, "spine_px": {"head": 0.5, "hips": 0.25}},
        ]
    }
    manifest = ManifestFile(
        schema_=2,
        source="simulation",
        study="s",
        seed=7,
        baseline="fixed",
        strategies=("foot", "stiffness"),
        variants=1,
        formats=("mp4",),
        render={"width": 1280},
        review="review/index.html",
        practice=entry("practice", "practice", 0, ("fixed",) * 3, runs=["runs/a"] * 3),
        clips=(entry("walk-foot-stiffness-v0", "walk:foot+stiffness", 0, ("foot", "fixed", "stiffness")),),
        attention=(entry("trap-1-walk", "attention", 0, ("fixed", "limp", "foot"), broken_panel="M", **seen),),
        solo=(),
    )
    (root / "clips").mkdir(parents=True)
    for clip in (manifest.practice, *manifest.clips, *manifest.attention):
        (root / clip.file).write_bytes(b"")
    (root / "manifest.json").write_text(json.dumps(manifest.to_json()))
    return manifest


def test_what_render_writes_reads_back_as_the_same_model(tmp_path: Path) -> None:
    manifest = written(tmp_path)
    raw = json.loads((tmp_path / "manifest.json").read_text())
    assert tuple(raw) == TOP_LEVEL and raw["schema"] == 2
    assert "broken_panel" not in raw["clips"][0] and raw["attention"][0]["broken_panel"] == "M"
    assert raw["attention"][0]["visibility"][0] is None and "runs" not in raw["clips"][0]
    assert raw["practice"]["files"] == {"mp4": {"file": "clips/practice.mp4", "sha256": "a" * 64, "codec": "h264"}}
    assert read_manifest(tmp_path) == manifest
    loaded = load_manifest(tmp_path)
    assert loaded.attention[0].broken_panel == "M" and loaded.clips[0].panels == ("foot", "fixed", "stiffness")
    assert [(s.format, s.path, s.sha256) for s in loaded.practice.sources] == [
        ("mp4", tmp_path.resolve() / "clips/practice.mp4", "a" * 64)
    ]


def test_a_schema_1_manifest_reads_its_one_webm(tmp_path: Path) -> None:
    manifest = load_manifest(write_stimuli(tmp_path, make_clips(("walk",), ("foot", "stiffness"))))
    assert [s.format for s in manifest.clips[0].sources] == ["webm"] and manifest.clips[0].sha256 is None


def edited(root: Path, change: Any) -> Path:
    write_stimuli(root, make_clips(("walk",), ("foot", "stiffness")))
    raw = json.loads((root / "manifest.json").read_text())
    change(raw)
    (root / "manifest.json").write_text(json.dumps(raw))
    return root


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda m: m.pop("variants"), "missing key 'variants'"),
        (lambda m: m["clips"][0].pop("gait"), "missing key 'clips.0.gait'"),
        (lambda m: m["clips"][1].update(variant="two"), "clips.1.variant: Input should be a valid integer"),
        (lambda m: m["clips"][0].update(clip_id="a b"), "clips.0.clip_id: 'a b' must be letters, digits"),
        (lambda m: m["clips"][0].update(panels=["foot"]), "clip 'walk-foot-stiffness-v0' must have 3 panel"),
        (lambda m: m.update(clips=[]), "lists no clips"),
        (lambda m: m["clips"][1].update(clip_id=m["clips"][0]["clip_id"]), "clip_id values are not unique"),
        (lambda m: m["clips"].pop(2), r"triad 'walk:foot\+stiffness' has variants \[0, 1\], expected 0..2"),
        (
            lambda m: m.update(attention=[{**m["clips"][0], "clip_id": "trap-1", "broken_panel": "X"}]),
            "every attention clip needs broken_panel L, M or R",
        ),
        (lambda m: m.update(attention=[{**m["clips"][0], "broken_panel": "L"}]), "attention clip ids must differ"),
    ],
)
def test_a_malformed_manifest_is_one_line_naming_the_field(tmp_path: Path, change: Any, message: str) -> None:
    root = edited(tmp_path, change)
    with pytest.raises(
        SpineStudyError, match=rf"^{tmp_path.resolve()}/manifest\.json: malformed manifest: {message}"
    ) as err:
        load_manifest(root)
    assert "\n" not in str(err.value)


def test_not_an_object_a_missing_clip_and_no_manifest_are_refused(tmp_path: Path) -> None:
    (tmp_path / "manifest.json").write_text("[]")
    with pytest.raises(SpineStudyError, match=r"malformed manifest: a JSON object expected, got list$"):
        load_manifest(tmp_path)
    root = edited(tmp_path / "gone", lambda m: m["clips"][0].update(file="clips/gone.webm"))
    with pytest.raises(SpineStudyError, match=r"^clip file missing: .*clips/gone\.webm$"):
        load_manifest(root)
    with pytest.raises(SpineStudyError, match=r"^no stimulus manifest at .*; run `spinestudy stimuli`"):
        load_manifest(tmp_path / "none")
