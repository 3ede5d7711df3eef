"""A real sweep on a two-worker LocalCluster: every output written, and a rerun simulates nothing."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from sim.experiments.batch import run_dir_for
from sim.experiments.sweep import COT_COLUMNS, run_sweep, strategies_for, sweep_configs
from spinestudy.cli import cli

SPEEDS = "0.3:0.5:0.2"
DURATION_S = 4.0  # ramp to 0.5 m/s (1 s) + 1 s settling leaves a 2 s steady window


@pytest.mark.slow
def test_sweep_writes_everything_and_caches(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    # block one run's directory with a file: that run fails, the rest of the sweep goes on
    blocked = sweep_configs("walk", strategies_for("fixed"), [0.5], [0.0], DURATION_S)[0]
    (out / "runs").mkdir(parents=True)
    run_dir_for(blocked, out / "runs").write_text("not a run")

    walk = run_sweep("walk", "fixed", out, vx=SPEEDS, duration=DURATION_S, workers=2)
    assert (walk.simulated, walk.cached, walk.failed) == (2, 0, 1)
    table = pd.read_csv(out / "cot.csv", keep_default_na=False)
    assert tuple(table.columns) == COT_COLUMNS
    failed = table[table.cmd_vx == 0.5].iloc[0]
    assert "not a run directory" in failed.error and failed.stable == False  # noqa: E712

    run_dir_for(blocked, out / "runs").unlink()
    assert run_sweep("walk", "fixed", out, vx=SPEEDS, duration=DURATION_S, workers=2).simulated == 1
    # the trot half goes to an already running cluster, as `--scheduler tcp://host:port` does
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0") as cluster:
        trot = run_sweep("trot", "fixed", out, vx=SPEEDS, duration=DURATION_S, scheduler=cluster.scheduler_address)
    assert (trot.simulated, trot.failed) == (2, 0)

    table = pd.read_csv(out / "cot.csv")
    assert len(table) == 4 and set(table.gait) == {"walk", "trot"}
    assert table.stable.all() and (table.cot > 0).all() and (table.cot_legs <= table.cot).all()
    assert table.mean_vx.tolist() == pytest.approx(table.cmd_vx.tolist(), rel=0.2)
    transitions = pd.read_csv(out / "transitions.csv")
    assert transitions.strategy.tolist() == ["fixed"]
    assert (transitions.walk_stable_cmd_vx_min.iloc[0], transitions.trot_stable_cmd_vx_max.iloc[0]) == (0.3, 0.5)
    for name in ("cot.png", "cot_legs.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    stamp = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/meta.json")}
    again = [run_sweep(g, "fixed", out, vx=SPEEDS, duration=DURATION_S, workers=2) for g in ("walk", "trot")]
    assert [r.simulated for r in again] == [0, 0] and [r.cached for r in again] == [2, 2]
    assert {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/meta.json")} == stamp


@pytest.mark.slow
def test_unreachable_scheduler_is_one_line_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = ["sweep", "--gait", "walk", "--vx", "0.3", "--out", str(out), "--scheduler", "tcp://127.0.0.1:1"]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code != 0 and "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in result.output
    assert not out.exists()


@pytest.mark.slow
def test_a_real_turning_sweep_gives_its_stable_range(tmp_path: Path) -> None:
    # 0.3 m/s is reached by 0.6 s, 0.2 rad/s by 0.2 s: 3 s leaves a 1.4 s steady window for the verdict
    out = tmp_path / "turn"
    report = run_sweep("turn", "fixed", out, vx="0.3", wz="-0.2:0.2:0.2", duration=3.0, workers=1)
    assert (report.simulated, report.failed) == (3, 0)
    table = pd.read_csv(out / "cot.csv")
    assert table.stable.all() and sorted(table.cmd_wz) == [-0.2, 0.0, 0.2]
    assert table.mean_wz.tolist() == pytest.approx(table.cmd_wz.tolist(), abs=0.04)
    transitions = pd.read_csv(out / "transitions.csv").iloc[0]
    assert (transitions.turn_range_wz_min, transitions.turn_range_wz_max) == (-0.2, 0.2)
    assert (out / "turn_range.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
