"""Sweep grids, crossover interpolation and table merging by hand; CLI input errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from sim.experiments.sweep import cot_figure, crossover_speed, merge_tables, parse_range, transitions_table
from spinestudy.cli import cli
from spinestudy.errors import SpineStudyError


def test_default_grids_have_the_original_sizes() -> None:
    walk, trot, turn = (
        parse_range("0.1:1.0:0.05", "--vx"),
        parse_range("0.1:1.8:0.05", "--vx"),
        parse_range("-1.2:1.2:0.1", "--wz"),
    )
    assert (len(walk), len(trot), len(turn)) == (19, 35, 25)
    assert walk[0] == 0.1 and walk[-1] == 1.0 and trot[-1] == 1.8
    assert 0.0 in turn and turn[0] == -1.2 and turn[-1] == 1.2
    np.testing.assert_array_equal(parse_range("0.3", "--vx"), [0.3])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("1:0:0.1", "end 0 is below start 1"),
        ("0:1:0", "step must be positive"),
        ("0:1:-0.1", "step must be positive"),
        ("a:b:c", "must be a:b:step with numbers"),
        ("0:1", "must be a:b:step or a single number"),
        ("nan:1:0.1", "must be finite"),
        ("0:100:0.01", "more than 1000"),
    ],
)
def test_bad_ranges_are_rejected(text: str, message: str) -> None:
    with pytest.raises(SpineStudyError, match=message):
        parse_range(text, "--vx")


def test_crossover_by_hand() -> None:
    # walk CoT = 1 + 2v, trot CoT = 2 - v: equal at v = 1/3
    v = np.round(np.arange(0.1, 0.65, 0.05), 10)
    assert crossover_speed((v, 1 + 2 * v), (v, 2 - v)) == pytest.approx(1 / 3)
    # trot only sampled from 0.2: interpolation on the union of the grids
    vt = v[v >= 0.2][::2]
    assert crossover_speed((v, 1 + 2 * v), (vt, 2 - vt)) == pytest.approx(1 / 3)
    assert math.isnan(crossover_speed((v, 1 + v), (v, 3 + v)))  # walking always cheaper
    assert math.isnan(crossover_speed((v[:1], v[:1]), (v, v)))


def row(gait: str, strategy: str, vx: float, cot: float, stable: bool = True) -> dict:
    return {
        "arm": "none",
        "gait": gait,
        "timing": "",
        "strategy": strategy,
        "cmd_vx": vx,
        "cmd_wz": 0.0,
        "stable": stable,
        "unstable_reason": "" if stable else "off-path",
        "cot": cot,
        "cot_legs": cot,
        "mean_vx": vx,
        "mean_wz": 0.0,
        "run_dir": "x",
        "error": "",
    }


def test_merge_replaces_only_the_same_runs() -> None:
    old = pd.DataFrame([row("walk", "fixed", 0.3, 1.0), row("walk", "fixed", 0.4, 1.1)])
    new = pd.DataFrame([row("walk", "fixed", 0.4, 2.0), row("trot", "fixed", 0.4, 0.9)])
    merged = merge_tables(old, new)
    assert len(merged) == 3
    assert merged.set_index(["gait", "cmd_vx"]).loc[("walk", 0.4), "cot"] == 2.0


def test_transitions_use_stable_runs_only() -> None:
    v = [0.2, 0.3, 0.4, 0.5]
    rows = [row("walk", "foot", x, 1 + 2 * x) for x in v] + [row("trot", "foot", x, 2 - x) for x in v]
    rows.append(row("trot", "foot", 0.6, 0.0, stable=False))
    t = transitions_table(pd.DataFrame(rows))
    assert t.loc[0, "crossover_vx"] == pytest.approx(1 / 3)
    assert (t.loc[0, "walk_stable_cmd_vx_min"], t.loc[0, "trot_stable_cmd_vx_max"]) == (0.2, 0.5)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--gait", "gallop"], "unknown sweep gait 'gallop'; valid gaits: walk, trot, turn"),
        (["--gait", "walk", "--strategy", "wobble"], "unknown strategy 'wobble'; use all or one of: fixed, stiffness"),
        (["--gait", "walk", "--vx", "1:0:0.1"], "--vx: end 0 is below start 1"),
        (["--gait", "turn", "--wz", "x"], "--wz must be"),
        (["--gait", "walk", "--workers", "0"], "--workers must be at least 1"),
    ],
)
def test_sweep_cli_rejects_bad_input_without_output(tmp_path: Path, args: list[str], message: str) -> None:
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["sweep", *args, "--out", str(out)])
    assert result.exit_code != 0
    assert message in result.output
    assert "Traceback" not in result.output
    assert not out.exists()


def test_sweep_cli_rejects_unwritable_output(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = CliRunner().invoke(cli, ["sweep", "--gait", "walk", "--vx", "0.3", "--out", str(blocker / "out")])
    assert result.exit_code != 0 and "is not a directory" in result.output


def test_figures_draw_straight_and_turning_runs() -> None:
    v = [0.2, 0.3, 0.4, 0.5]
    rows = [row("walk", "foot", x, 1 + 2 * x) for x in v] + [row("trot", "foot", x, 2 - x) for x in v]
    turning = [dict(row("turn", "foot", 0.3, 3.0 + abs(w)), cmd_wz=w) for w in (-0.5, 0.0, 0.5)]
    table = pd.DataFrame(rows + turning)
    fig = cot_figure(table, transitions_table(table), "cot")
    straight, turn = fig.axes
    assert len(straight.get_lines()) == 3  # walk, trot and the crossover marker
    assert straight.get_lines()[2].get_xdata()[0] == pytest.approx(1 / 3)
    assert turn.get_lines()[0].get_xdata().tolist() == [-0.5, 0.0, 0.5]
    only_turning = pd.DataFrame(turning)
    assert len(cot_figure(only_turning, transitions_table(only_turning), "cot_legs").axes) == 2


def test_each_arm_gets_its_own_curves_and_crossovers() -> None:
    v = [0.2, 0.3, 0.4, 0.5]
    none = [row("walk", "foot", x, 1 + 2 * x) for x in v] + [row("trot", "foot", x, 2 - x) for x in v]
    # the original arm: walk CoT 1 + 4v against the same trot, crossing at v = 1/5
    original = [dict(row("walk", "foot", x, 1 + 4 * x), arm="original") for x in v]
    original += [dict(row("trot", "foot", x, 2 - x), arm="original") for x in [0.1, *v]]
    original += [dict(row("walk", "foot", 0.1, 1.4), arm="original")]
    table = merge_tables(pd.DataFrame(none), pd.DataFrame(original))
    assert len(table) == len(none) + len(original) and set(table.arm) == {"none", "original"}
    t = transitions_table(table).set_index("arm")
    assert t.loc["none", "crossover_vx"] == pytest.approx(1 / 3)
    assert t.loc["original", "crossover_vx"] == pytest.approx(0.2)
    assert len(cot_figure(table, transitions_table(table), "cot").axes) == 2  # a row of panels per arm
    # an older table without the column is the default arm: a rerun of it replaces its rows
    again = merge_tables(pd.DataFrame(none).drop(columns="arm"), pd.DataFrame([row("walk", "foot", 0.2, 9.0)]))
    assert len(again) == len(none) and again.loc[again.cmd_vx == 0.2].query("gait == 'walk'").cot.item() == 9.0


@pytest.mark.parametrize("option", ["--arm", "--compat"])  # --compat: the option's older name
def test_sweep_cli_rejects_an_unknown_arm(tmp_path: Path, option: str) -> None:
    result = CliRunner().invoke(cli, ["sweep", "--gait", "walk", option, "paper", "--out", str(tmp_path / "out")])
    assert result.exit_code != 0 and "unknown arm 'paper'; valid arms: none, original" in result.output
    assert not (tmp_path / "out").exists()
