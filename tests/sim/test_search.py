"""Search grids (sizes, rear mirroring), grid-file validation and candidate TOML round trips."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from click.testing import CliRunner

from sim.control.strategies import load_strategy
from sim.experiments.search import SEARCH_FILE, candidate_toml, load_grid, search_config
from spinestudy.cli import cli
from spinestudy.errors import SpineStudyError


@pytest.mark.parametrize(("family", "size"), [("stiffness", 648), ("time", 6144), ("foot", 729)])
def test_paper_grid_sizes(family: str, size: int) -> None:
    grid = load_grid(family)
    assert grid.size() == size == len(grid.candidates())


def test_rear_joints_mirror_the_front() -> None:
    stiff = load_grid("stiffness").candidates()[0]
    assert stiff["rear_pitch"]["kp_phase_deg"] == stiff["front_pitch"]["kp_phase_deg"] + 180.0
    assert stiff["rear_pitch"]["kp_amplitude"] == 2 * stiff["front_pitch"]["kp_amplitude"]
    assert stiff["rear_pitch"]["kd"] == stiff["front_pitch"]["kd"]
    assert stiff["rear_yaw"]["kp_phase_deg"] == 360.0
    foot = load_grid("foot").candidates()[-1]
    assert foot["rear_pitch"]["kp"] == 2 * foot["front_pitch"]["kp"] and foot["rear_yaw"] == foot["front_yaw"]


def test_candidates_run_at_the_filmed_commands() -> None:
    grid = load_grid("time")
    small = replace(grid, pitch={k: v[:2] for k, v in grid.pitch.items()}, yaw={k: v[:1] for k, v in grid.yaw.items()})
    configs = [search_config(small, "turn", table) for table in small.candidates()]
    assert len(configs) == 16
    assert {(c.strategy, c.cmd_vx, c.cmd_wz, c.duration) for c in configs} == {("time-opt", 0.3, -0.5, 10.0)}
    assert len({c.digest() for c in configs}) == 16
    assert configs[0].strategy_params == small.candidates()[0]


def test_candidate_toml_loads_as_a_strategy(tmp_path: Path) -> None:
    params = load_grid("time").candidates()[7]
    path = tmp_path / "candidate-01.toml"
    path.write_text(candidate_toml("time-opt", "walk", params, "rank 1\nproduced by: spinestudy search"))
    strategy = load_strategy("time-opt", "walk", path)
    assert strategy.name == "time-opt"
    assert path.read_text().startswith("# rank 1\n# produced by: spinestudy search\n[time-opt.walk]")


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("kp = [16.0, 32.0]", "kp = []"), r"\[time\]: pitch\.kp: Tuple should have at least 1 item"),
        (("kp = [16.0, 32.0]", "kp = [16.0, nan]"), r"pitch\.kp\.1: Input should be a finite number"),
        (("kp = [16.0, 32.0]", "stiff = [1.0]"), "must list values for exactly amplitude_deg, phase_deg, kp, kd"),
        (('strategy = "time-opt"', 'strategy = "fixed"'), "must name a strategy with parameters"),
        (
            ("spine_range = 0.0\nspine_power = 0.002\n", "spine_range = 0.0\n"),
            r"missing key .weights\.spine_power.",
        ),
        (
            ("pitch = { phase_deg = { add = 180.0 } }", "pitch = { phase_deg = { times = 2 } }"),
            "unknown key 'rear.pitch.phase_deg.times'",
        ),
    ],
)
def test_malformed_grid_is_rejected(tmp_path: Path, edit: tuple[str, str], message: str) -> None:
    text = SEARCH_FILE.read_text()
    assert edit[0] in text
    path = tmp_path / "grid.toml"
    path.write_text(text.replace(edit[0], edit[1]))
    with pytest.raises(SpineStudyError, match=message):
        load_grid("time", path)


def test_unknown_family_names_the_valid_ones() -> None:
    with pytest.raises(SpineStudyError, match="no \\[wiggle\\] section; it has: stiffness, foot, time"):
        load_grid("wiggle")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--strategy", "time", "--gait", "gallop"], "unknown search gait 'gallop'; valid gaits: walk, trot, turn"),
        (["--strategy", "time", "--gait", "walk", "--top", "0"], "--top must be at least 1"),
        (["--strategy", "time", "--gait", "walk", "--grid", "/nonexistent.toml"], "cannot read grid file"),
    ],
)
def test_search_cli_rejects_bad_input_without_output(tmp_path: Path, args: list[str], message: str) -> None:
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["search", *args, "--out", str(out)])
    assert result.exit_code != 0 and message in result.output and "Traceback" not in result.output
    assert not out.exists()
