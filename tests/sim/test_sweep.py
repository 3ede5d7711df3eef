"""Sweep grids, crossover interpolation and table merging by hand; CLI input errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from sim.experiments.sweep import (
    cot_figure,
    crossover_interval,
    crossover_speed,
    curve_noise,
    merge_tables,
    parse_range,
    stable_turn_range,
    transitions_table,
    turn_range_figure,
)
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


def test_curve_noise_by_hand() -> None:
    # log CoT = 1 + 0.5 v exactly, then +e, -e, +e, ... : each interior point sits 2e off the line through its
    # neighbours (on an even grid a = b = 1/2), so every pseudo-residual is 2e / sqrt(1.5), and that times 1.4826
    v = np.round(np.arange(0.1, 0.65, 0.05), 10)
    e = 0.01
    cot = np.exp(1 + 0.5 * v + e * (-1) ** np.arange(len(v)))
    assert curve_noise(v, cot) == pytest.approx(1.4826 * 2 * e / math.sqrt(1.5))
    assert curve_noise(v, np.exp(1 + 0.5 * v)) == pytest.approx(0.0, abs=1e-12)  # no scatter about a trend
    # uneven grid: 0.1, 0.2, 0.5 and the middle point 0.03 above the chord (a = 0.75, b = 0.25)
    y = np.array([0.0, 0.25 * 0.3 + 0.03, 0.3])
    assert curve_noise(np.array([0.1, 0.2, 0.5]), np.exp(y)) == pytest.approx(
        1.4826 * 0.03 / math.sqrt(0.75**2 + 0.25**2 + 1)
    )
    assert math.isnan(curve_noise(v[:2], cot[:2]))


def test_crossover_interval_by_hand() -> None:
    # walk 1 + 2v, trot 2 - v cross at 1/3, between 0.30 (gap g0 = 1.7 - 1.6 = 0.1) and 0.35 (g1 = 1.65 - 1.7
    # = -0.05). Crossing v = 0.30 + h g0 / (g0 - g1), h = 0.05: dv/dg0 = -h g1 / 0.15^2 = 1/9, dv/dg1 = h g0 / 0.15^2
    # = 2/9. A relative noise s on every run gives var g0 = s^2 (1.7^2 + 1.6^2) = 5.45 s^2 and var g1 = s^2 (1.65^2
    # + 1.7^2) = 5.6125 s^2, so sd(v) = s sqrt(5.45 / 81 + 4 x 5.6125 / 81) = 0.5869 s. With s = 0.002 (small
    # enough for this linearisation: sd(g1) is 9 % of g1) the 95 % interval is 1/3 -+ 1.96 x 0.5869 x 0.002
    v = np.round(np.arange(0.1, 0.65, 0.05), 10)
    walk, trot = (v, 1 + 2 * v), (v, 2 - v)
    low, high, share = crossover_interval(walk, trot, 0.002, 0.002)
    assert share == 1.0
    assert (low + high) / 2 == pytest.approx(1 / 3, abs=0.0005)
    assert high - low == pytest.approx(2 * 1.96 * 0.5869 * 0.002, rel=0.1)
    assert crossover_interval(walk, trot, 0.002, 0.002) == (low, high, share)  # a fixed seed: reproducible
    assert crossover_interval(walk, trot, 0.0, 0.0) == pytest.approx((1 / 3, 1 / 3, 1.0))  # no noise: the point
    assert math.isnan(crossover_interval(walk, trot, math.nan, 0.01)[0])
    low, high, share = crossover_interval((v, 1 + v), (v, 3 + v), 0.01, 0.01)  # walking always far cheaper
    assert math.isnan(low) and math.isnan(high) and share == 0.0


@pytest.mark.parametrize(
    ("wz", "stable", "expected"),
    [
        ([-0.2, -0.1, 0.0, 0.1, 0.2], [True] * 5, (-0.2, 0.2)),  # stable to both ends of the grid
        ([-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3], [True, False, True, True, True, True, False], (-0.1, 0.2)),
        ([-0.1, 0.0, 0.1, 0.2, 0.3], [True, True, False, True, True], (-0.1, 0.0)),  # 0.2 and 0.3 lie past a gap
        ([-0.1, 0.0, 0.1], [True, False, True], (math.nan, math.nan)),  # ω = 0 itself unstable
        ([0.1, 0.2], [True, True], (math.nan, math.nan)),  # ω = 0 not swept
        ([0.0, 0.1, 0.1, 0.2], [True, True, False, True], (0.0, 0.0)),  # one of two runs at 0.1 unstable
        ([0.2, -0.1, 0.1, 0.0, -0.2], [False, True, True, True, True], (-0.2, 0.1)),  # any order
    ],
)
def test_stable_turn_range_by_hand(wz: list[float], stable: list[bool], expected: tuple[float, float]) -> None:
    assert stable_turn_range(np.array(wz), np.array(stable)) == pytest.approx(expected, nan_ok=True)


def test_transitions_and_figure_carry_the_turning_range_and_the_intervals() -> None:
    v = np.round(np.arange(0.1, 0.65, 0.05), 10)
    wiggle = 0.01 * (-1) ** np.arange(len(v))
    # log CoT linear in speed (no curvature to count as noise): walk 0.2 + 1.2 v -+ 0.01, trot 1 - v
    rows = [row("walk", "foot", x, math.exp(0.2 + 1.2 * x + w)) for x, w in zip(v, wiggle, strict=True)]
    rows += [row("trot", "foot", x, math.exp(1 - x)) for x in v]
    rates = np.round(np.arange(-1.0, 1.05, 0.1), 10)
    rows += [dict(row("turn", "foot", 0.3, 3.0, stable=abs(w + 0.6) > 1e-9 and w < 0.75), cmd_wz=w) for w in rates]
    table = pd.DataFrame(rows)
    t = transitions_table(table).iloc[0]
    assert (t.turn_range_wz_min, t.turn_range_wz_max) == pytest.approx((-0.5, 0.7))
    assert (t.turn_stable_cmd_wz_min, t.turn_stable_cmd_wz_max) == pytest.approx((-1.0, 0.7))  # the span, gap and all
    assert t.walk_cot_noise == pytest.approx(1.4826 * 0.02 / math.sqrt(1.5)) and t.trot_cot_noise == pytest.approx(0)
    assert t.crossover_vx == pytest.approx(0.8 / 2.2, abs=0.01)
    assert t.crossover_vx_low < t.crossover_vx < t.crossover_vx_high and t.crossover_vx_share == 1.0
    assert t.crossover_vx_high - t.crossover_vx_low < 0.05
    figure = cot_figure(table, transitions_table(table), "cot")
    bars = figure.axes[0].collections[0].get_segments()[0]
    assert bars[:, 0].tolist() == pytest.approx([t.crossover_vx_low, t.crossover_vx_high])
    (ax,) = turn_range_figure(table, transitions_table(table)).axes
    stable_dots, unstable = ax.get_lines()
    assert len(stable_dots.get_xdata()) == 21 - 4
    assert sorted(unstable.get_xdata()) == pytest.approx([-0.6, 0.8, 0.9, 1.0])
    assert ax.collections[0].get_segments()[0][:, 0].tolist() == pytest.approx([-0.5, 0.7])
    assert [label.get_text() for label in ax.get_yticklabels()] == ["foot [none]"]
