"""Video files and the triad splicer, on real VP9 files decoded by PyAV and OpenCV."""

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from render.splice import central_crop, splice_clips
from render.video import encode_clip, read_frames
from spinestudy.cli import cli
from spinestudy.errors import SpineStudyError
from tests.render.opencv import decode_with_opencv
from tests.videos import probe

WIDTH, HEIGHT, FPS = 640, 480, 30


def _frames(seed: int, count: int) -> list[np.ndarray]:
    """A smooth colour field per clip, with a block that moves 4 px per frame (easy to compress)."""
    colour = np.array([(200, 60, 60), (60, 200, 60), (60, 60, 200), (120, 120, 120)][seed % 4])
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH]
    base = np.clip(colour + 0.1 * np.stack([x, y, x + y], axis=-1) % 40, 0, 255).astype(np.uint8)
    frames = []
    for i in range(count):
        frame = base.copy()
        frame[200:280, 100 + 4 * i : 180 + 4 * i] = 255 - colour
        frames.append(frame)
    return frames


def _mean_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a.astype(int) - b.astype(int)).mean())


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> tuple[list[Path], list[list[np.ndarray]]]:
    folder = tmp_path_factory.mktemp("clips")
    paths, frames = [], []
    for seed, count in ((1, 12), (2, 10), (3, 11)):
        path = folder / f"clip{seed}.webm"
        encode_clip(_frames(seed, count), path, FPS)
        paths.append(path)
        frames.append(list(read_frames(path)))
    return paths, frames


def test_encoded_clips_decode_in_opencv_with_their_size_and_length(sources) -> None:
    paths, _ = sources
    decoded = decode_with_opencv(paths[0])
    assert len(decoded) == 12 and decoded[0].shape == (HEIGHT, WIDTH, 3)
    info = probe(paths[0])
    assert (info.width, info.height, info.fps, info.frames, info.duration_s) == (WIDTH, HEIGHT, FPS, 12, 0.4)
    original = _frames(1, 12)
    assert _mean_error(decoded[5][:, :, ::-1], original[5]) < 3.0  # OpenCV gives BGR


def test_splice_puts_central_crops_side_by_side_and_ends_with_the_shortest(sources, tmp_path) -> None:
    paths, frames = sources
    info = splice_clips(paths, tmp_path / "triad.webm")
    assert (info.width, info.height, info.frames) == (768, 480, 10)
    spliced = list(read_frames(tmp_path / "triad.webm"))
    assert len(spliced) == 10 and spliced[0].shape == (480, 768, 3)
    for index in (0, 9):
        for panel in range(3):
            crop = spliced[index][:, 256 * panel : 256 * (panel + 1)]
            np.testing.assert_array_equal(central_crop(frames[panel][index], 256).shape, crop.shape)
            assert _mean_error(crop, frames[panel][index][:, 192:448]) < 3.0
            wrong = (panel + 1) % 3
            assert _mean_error(crop, frames[wrong][index][:, 192:448]) > 20.0


def test_full_width_splice_from_the_command_line(sources, tmp_path) -> None:
    paths, frames = sources
    out = tmp_path / "wide.webm"
    result = CliRunner().invoke(cli, ["splice", *map(str, paths), "--out", str(out), "--full-width"])
    assert result.exit_code == 0, result.output
    assert "1920x480, 10 frames at 30 fps" in result.output
    first = next(read_frames(out))
    assert _mean_error(first[:, 640:1280], frames[1][0]) < 3.0


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["a.webm", "b.webm"], "a triad has 3 panels; got 2 clips"),
        (["missing.webm", "b.webm", "c.webm"], "clip not found: missing.webm"),
        (["text.webm", "b.webm", "c.webm"], "text.webm is not a readable video"),
        (["b.webm", "b.webm", "small.webm"], "need the same height and frame rate"),
        (["b.webm", "b.webm", "b.webm", "--panel-width", "700"], "panel width 700 must be even and between 0 and"),
    ],
)
def test_bad_splice_input_is_one_clear_error_and_writes_nothing(
    sources, tmp_path, monkeypatch, arguments, message
) -> None:
    paths, _ = sources
    monkeypatch.chdir(tmp_path)
    Path("b.webm").write_bytes(paths[1].read_bytes())
    Path("c.webm").write_bytes(paths[2].read_bytes())
    Path("text.webm").write_text("not a video")
    encode_clip([np.zeros((240, 320, 3), np.uint8)] * 2, Path("small.webm"), FPS)
    result = CliRunner().invoke(cli, ["splice", *arguments, "--out", "triad.webm"])
    assert result.exit_code == 1
    assert message in result.output
    assert "Traceback" not in result.output
    assert not Path("triad.webm").exists()
    assert not list(tmp_path.glob(".*"))  # no partial file left behind


def test_an_odd_frame_size_is_refused_before_any_file_appears(tmp_path) -> None:
    with pytest.raises(SpineStudyError, match="must be even"):
        encode_clip([np.zeros((481, 640, 3), np.uint8)], tmp_path / "odd.webm", FPS)
    assert list(tmp_path.iterdir()) == []
