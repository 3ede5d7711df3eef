"""`spinestudy simulate`: a short real run, and one clear line for each bad input."""

import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from sim.runs.runlog import read_run
from spinestudy.cli import cli


def test_simulate_writes_a_run_directory(tmp_path: Path) -> None:
    result = CliRunner().invoke(
        cli, ["simulate", "--gait", "stand", "--duration", "0.5", "--out", str(tmp_path / "run")]
    )
    assert result.exit_code == 0, result.output
    assert "stand/fixed: stable" in result.output
    run = read_run(tmp_path / "run")
    assert len(run.timeseries) == 100 and run.meta["duration"] == 0.5


def test_a_gait_runs_at_its_own_command_unless_a_flag_overrides_it(tmp_path: Path) -> None:
    out = tmp_path / "run"
    result = CliRunner().invoke(
        cli, ["simulate", "--gait", "turn", "--wz", "-0.2", "--duration", "0.05", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    meta = read_run(out).meta
    assert (meta["cmd_vx"], meta["cmd_wz"]) == (0.3, -0.2)  # vx from gaits.toml, wz from the flag


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--gait", "gallop"], "unknown gait 'gallop'; valid gaits: stand, limp, trot, turn, walk"),
        (["--gait", "stand", "--duration", "-2"], "duration must be in (0, 600] s, got -2"),
        (["--gait", "walk", "--vx", "nan"], "cmd_vx must be a finite number, got nan"),
    ],
)
def test_bad_input_is_one_line_and_leaves_no_output(tmp_path: Path, args: list[str], message: str) -> None:
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "spinestudy", "simulate", *args, "--out", str(out)], capture_output=True, text=True
    )
    assert proc.returncode == 1
    assert proc.stderr.strip() == f"Error: {message}"
    assert not out.exists()


def test_an_unwritable_output_directory_is_one_line_and_leaves_nothing(tmp_path: Path) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "spinestudy",
            "simulate",
            "--gait",
            "stand",
            "--duration",
            "0.1",
            "--out",
            str(blocker / "run"),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 1
    assert (
        proc.stderr.strip().splitlines()[-1]
        == f"Error: cannot write to output directory {blocker / 'run'}: Not a directory"
    )
    assert "Traceback" not in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]
