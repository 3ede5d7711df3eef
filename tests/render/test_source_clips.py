"""The outside clips' table and checks: each bad input is one line naming the file, before anything is built."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from render.source_clips import SourceClip, check_source_clips, fitted, read_clip_table, sampled_frames
from spinestudy.cli import cli
from spinestudy.errors import SpineStudyError
from spinestudy.study import parse_study
from tests.render.lavfi import lavfi_clip

STUDY = """
[study]
name = "outside"
seed = 5
baseline = "fixed"
strategies = ["foot", "stiffness"]
duration_s = 1.0
variants = 2

[gaits.walk]
vx = 0.3

[render]
width = 160
height = 120
fps = 10
panel_width = 64

[stimuli]
source = "clips"
clips = "clips"
"""
CONDITIONS = ("fixed", "foot", "stiffness")
PATTERNS = dict(zip(CONDITIONS, ("testsrc", "testsrc2", "rgbtestsrc"), strict=True))


def study(text: str = STUDY):
    import tomllib

    return parse_study(tomllib.loads(text), "study.toml")


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    """One clip per condition of the one gait, and a table naming them with a cot each."""
    folder = tmp_path_factory.mktemp("clips")
    for condition in CONDITIONS:
        lavfi_clip(folder / f"{condition}.mp4", pattern=PATTERNS[condition])
    table = ["condition,gait,file,cot", *(f"{c},walk,{c}.mp4,{i + 1}.5" for i, c in enumerate(CONDITIONS))]
    (folder / "clips.csv").write_text("\n".join(table) + "\n")
    return folder


def with_table(good: Path, tmp_path: Path, lines: list[str]) -> Path:
    """`good`'s clips beside another table."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    for clip in good.glob("*.mp4"):
        (tmp_path / clip.name).symlink_to(clip)
    (tmp_path / "clips.csv").write_text("\n".join(lines) + "\n")
    return tmp_path


def rows(*extra: str, header: str = "condition,gait,file") -> list[str]:
    return [header, *(f"{c},walk,{c}.mp4" for c in CONDITIONS), *extra]


def error(folder: Path, text: str = STUDY) -> str:
    with pytest.raises(SpineStudyError) as caught:
        check_source_clips(study(text), folder, say=lambda _line: None)
    message = str(caught.value)
    assert "\n" not in message
    return message


def test_good_clips_pass_with_their_size_rate_length_cot_and_hash(good) -> None:
    clips = check_source_clips(study(), good)
    assert list(clips) == [("walk", c) for c in CONDITIONS]
    fixed = clips["walk", "fixed"]
    assert (fixed.width, fixed.height, fixed.fps, fixed.duration_s, fixed.cot) == (64, 48, 10, 1.0, 1.5)
    assert clips["walk", "stiffness"].cot == 3.5
    assert len(fixed.sha256) == 64 and fixed.sha256 != clips["walk", "foot"].sha256
    assert not fixed.audio


def test_without_a_table_the_clips_are_named_gait_slash_condition(good, tmp_path) -> None:
    for condition in CONDITIONS:
        (tmp_path / "walk").mkdir(exist_ok=True)
        (tmp_path / "walk" / f"{condition}.mp4").symlink_to(good / f"{condition}.mp4")
    found = read_clip_table(tmp_path)
    assert sorted((row.gait, row.condition, row.cot) for row in found) == [("walk", c, None) for c in CONDITIONS]


@pytest.mark.parametrize(
    ("lines", "message"),
    [
        (
            ["gait,condition,file"],
            r"clips.csv: the header must be condition,gait,file\[,cot\], not 'gait,condition,file'",
        ),
        (rows(header="condition,gait,file,speed"), "the header must be condition,gait,file[,cot]"),
        (["condition,gait,file"], "clips.csv: lists no clips"),
        (rows("foot,walk"), "clips.csv line 5: 2 fields, the header names 3"),
        (rows(",walk,fixed.mp4"), "clips.csv line 5: condition is empty"),
        (rows("foot,walk,stiffness.mp4"), "clips.csv line 5: foot in walk is listed twice (also line 3)"),
        (
            ["condition,gait,file,cot", "fixed,walk,fixed.mp4,-1", "foot,walk,foot.mp4,", "stiffness,walk,s.mp4,"],
            "clips.csv line 2: cot must be a positive number (the clip's cost of transport), not '-1'",
        ),
        (
            ["condition,gait,file,cot", "fixed,walk,fixed.mp4,fast"],
            "clips.csv line 2: cot must be a positive number",
        ),
        (
            rows("time-real,walk,foot.mp4"),
            "clips.csv line 5: foot.mp4 is of condition 'time-real', which the study does not show",
        ),
        (rows("fixed,trot,fixed.mp4"), "clips.csv line 5: fixed.mp4 is of gait 'trot', which the study does not show"),
        (rows()[:-1], "clips.csv: no clip of stiffness in walk; the study shows every condition"),
        (rows()[:-1] + ["stiffness,walk,missing.mp4"], "missing.mp4: no such clip ("),
    ],
)
def test_a_bad_table_is_one_line_naming_the_file(good, tmp_path, lines, message) -> None:
    found = error(with_table(good, tmp_path, lines))
    assert message.replace("\\", "") in found if "\\" in message else message in found
    assert str(tmp_path) in found


def test_a_missing_folder_or_one_without_clips_is_named(tmp_path) -> None:
    assert error(tmp_path / "nowhere") == f"clips folder not found: {tmp_path / 'nowhere'}"
    assert error(tmp_path).startswith(f"{tmp_path}: no clips.csv and no GAIT/CONDITION.mp4 files")


def replaced(good: Path, tmp_path: Path, name: str, make) -> Path:
    """`good`'s clips and table, with the clip `name` made by `make(path)` instead."""
    folder = with_table(good, tmp_path, rows())
    (folder / name).unlink()
    make(folder / name)
    return folder


def test_a_file_that_is_not_a_video_is_named(good, tmp_path) -> None:
    folder = replaced(good, tmp_path, "foot.mp4", lambda path: path.write_text("not a video\n"))
    assert error(folder).startswith(f"{folder / 'foot.mp4'}: not a readable video (")


def test_a_file_without_video_is_named(good, tmp_path) -> None:
    import av

    def sound(path: Path) -> None:
        with av.open(str(path), mode="w", format="mp4") as output:
            stream = output.add_stream("aac", rate=44100)
            with av.open("sine=duration=1", format="lavfi") as sine:
                for frame in sine.decode(audio=0):
                    frame.pts = None
                    for part in av.AudioResampler("fltp", "mono", 44100).resample(frame):
                        output.mux(stream.encode(part))
            output.mux(stream.encode(None))

    folder = replaced(good, tmp_path, "foot.mp4", sound)
    assert error(folder).startswith(f"{folder / 'foot.mp4'}: has no video stream")


def test_a_clip_shorter_than_the_study_is_named(good, tmp_path) -> None:
    folder = replaced(good, tmp_path, "foot.mp4", lambda path: lavfi_clip(path, seconds=0.6))
    assert error(folder) == (
        f"{folder / 'foot.mp4'}: 0.60 s long, shorter than the study's [study] duration_s = 1 "
        f"({folder / 'clips.csv'} line 3)"
    )


def test_a_gait_filmed_at_two_frame_rates_or_sizes_is_refused(good, tmp_path) -> None:
    folder = replaced(good, tmp_path / "rate", "stiffness.mp4", lambda path: lavfi_clip(path, fps=20))
    assert error(folder) == (
        f"{folder / 'stiffness.mp4'}: 20 fps, but fixed.mp4 of the same gait (walk) is 10 fps: film every clip of a "
        "gait at one frame rate, so that no panel is resampled unlike its neighbours"
    )
    folder = replaced(good, tmp_path / "size", "foot.mp4", lambda path: lavfi_clip(path, size=(80, 48)))
    assert error(folder).startswith(f"{folder / 'foot.mp4'}: 80x48, but fixed.mp4 of the same gait (walk) is 64x48")


def test_an_audio_track_is_stripped_and_said(good, tmp_path) -> None:
    folder = replaced(good, tmp_path, "foot.mp4", lambda path: lavfi_clip(path, audio=True))
    said: list[str] = []
    clips = check_source_clips(study(), folder, said.append)
    assert clips["walk", "foot"].audio
    assert said == [f"{folder / 'foot.mp4'}: its audio track is stripped (participants see the video only)"]


def test_trap_attention_checks_are_refused_since_outside_clips_show_no_fallen_robot(good) -> None:
    message = error(good, STUDY + '\n[survey.attention]\ncount = 2\nkind = "trap"\n')
    assert 'kind = "trap" needs trap clips of a fallen robot' in message


def test_the_command_stops_in_one_line_before_writing_anything(good, tmp_path) -> None:
    (tmp_path / "study.toml").write_text(STUDY)
    folder = replaced(good, tmp_path / "clips", "foot.mp4", lambda path: lavfi_clip(path, seconds=0.5))
    out = tmp_path / "stimuli"
    result = CliRunner().invoke(
        cli, ["stimuli", "--study", str(tmp_path / "study.toml"), "--out", str(out), "--from-clips", str(folder)]
    )
    assert result.exit_code != 0
    assert "Traceback" not in result.output
    assert f"{folder / 'foot.mp4'}: 0.50 s long, shorter than" in result.output.strip().splitlines()[-1]
    assert not out.exists()


def frames_of(clip: SourceClip, count: int, fps: int) -> list[float]:
    return [round(float(frame.time), 3) for frame in sampled_frames(clip, count, fps)]


def test_frames_are_sampled_at_the_study_rate_from_the_first(good, tmp_path) -> None:
    """A 20 fps clip at 10 fps shows every other frame; a 10 fps clip at 20 fps shows each frame twice."""
    fast = replaced(good, tmp_path, "foot.mp4", lambda path: lavfi_clip(path, fps=20))
    clip = check_source_clips(study(), good)["walk", "fixed"]
    twenty = SourceClip(**{**clip.__dict__, "path": fast / "foot.mp4"})
    assert frames_of(twenty, 10, 10) == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9]
    assert frames_of(clip, 6, 20) == [0.0, 0.0, 0.1, 0.1, 0.2, 0.2]


def test_a_frame_is_scaled_to_cover_the_panel_and_cropped_to_its_centre() -> None:
    """A 960x540 frame into a 300x540 panel keeps columns 330..629 (the simulated panel's central crop);
    a 64x48 frame into 64x120 is scaled 2.5 times to 160x120 and keeps columns 48..111 of that."""
    wide = np.zeros((540, 960, 3), np.uint8)
    wide[:, :, 0] = np.arange(960) % 256
    assert np.array_equal(fitted(wide, 300, 540), wide[:, 330:630])
    small = np.zeros((48, 64, 3), np.uint8)
    small[:, 32:] = 255  # the right half white: 160 px scaled, the edge at 80, so 32 dark columns then 32 white
    panel = fitted(small, 64, 120)
    assert panel.shape == (120, 64, 3)
    assert (panel[:, :30] == 0).all() and (panel[:, 34:] == 255).all()
