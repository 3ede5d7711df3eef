"""`spinestudy render`: a run log becomes a clip that OpenCV decodes, with one-line errors for bad input."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from render.gl import LIBRARY_ENV
from spinestudy.cli import cli
from tests.render.opencv import decode_with_opencv
from tests.render.runlogs import walking_log
from tests.videos import probe


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return walking_log(tmp_path_factory.mktemp("runs") / "walk", seconds=1.0)


def test_render_writes_a_clip_opencv_decodes(run_dir, tmp_path) -> None:
    out = tmp_path / "clip.webm"
    args = ["render", str(run_dir), "--out", str(out), "--fps", "12", "--width", "320", "--height", "240"]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    assert "320x240, 12 frames at 12 fps" in result.output
    frames = decode_with_opencv(out)
    assert len(frames) == 12 and frames[0].shape == (240, 320, 3)
    info = probe(out)
    assert (info.fps, info.duration_s) == (12, 1.0)
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).max() > 30  # the robot walked


def test_a_camera_file_moves_the_view(run_dir, tmp_path) -> None:
    camera = tmp_path / "camera.toml"
    camera.write_text("[camera]\neye_m = [0.0, 2.5, 0.6]\nfov_deg = 40\n")
    outs = []
    for name, extra in (("default", []), ("side", ["--camera", str(camera)])):
        out = tmp_path / f"{name}.webm"
        args = ["render", str(run_dir), "--out", str(out), "--fps", "2", "--width", "160", "--height", "120", *extra]
        assert CliRunner().invoke(cli, args).exit_code == 0
        outs.append(decode_with_opencv(out)[0])
    assert np.abs(outs[0].astype(int) - outs[1].astype(int)).mean() > 10


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["{empty}"], "is not a run directory: meta.json is missing"),
        (["{run}", "--width", "321"], "video size 321x540 must be even"),
        (["{run}", "--camera", "{missing}"], "cannot read camera file"),
        (["{run}", "--fps", "0"], "Invalid value for '--fps'"),
    ],
)
def test_bad_render_input_is_one_clear_error_and_writes_nothing(run_dir, tmp_path, arguments, message) -> None:
    (tmp_path / "empty").mkdir()
    names = {"empty": tmp_path / "empty", "run": run_dir, "missing": tmp_path / "nope.toml"}
    out = tmp_path / "clip.webm"
    result = CliRunner().invoke(cli, ["render", *(a.format(**names) for a in arguments), "--out", str(out)])
    assert result.exit_code != 0
    assert message in result.output and "Traceback" not in result.output
    assert not out.exists()


def test_missing_osmesa_is_one_line_naming_the_package(run_dir, tmp_path) -> None:
    """A fresh process, as a user runs it, with the loader pointed at a library that does not exist."""
    out = tmp_path / "clip.webm"
    env = {**os.environ, LIBRARY_ENV: str(tmp_path / "libOSMesa.so.8")}
    proc = subprocess.run(
        [sys.executable, "-m", "spinestudy", "render", str(run_dir), "--out", str(out)],
        capture_output=True, text=True, env=env,
    )  # fmt: skip
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "install the Debian package libosmesa6" in lines[0], proc.stderr
    assert not out.exists()
