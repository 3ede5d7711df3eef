"""Every strategy walks, trots and turns (both ways) for 10 s in DART, stable, its spine moving.

The 20 runs share one session fixture and run in parallel on a two-worker LocalCluster; the 15 at the
shipped study's commands are its own runs (`shipped_runs`), made once per session.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from sim.control.gait import load_gait
from sim.control.model import LEGS, SPINE_JOINTS
from sim.defaults import STRATEGY_NAMES
from sim.experiments.batch import RunOutcome, run_batch
from sim.plots.hildebrand import save_footfall_plots
from sim.runs.footfall import analyse_footfall
from sim.runs.run import RunConfig
from sim.runs.runlog import read_run

COMMANDS = {"walk": (0.3, 0.0), "trot": (0.6, 0.0), "turn": (0.3, -0.5)}
CASES = [(s, g) for g in COMMANDS for s in STRATEGY_NAMES]
LEFT_TURNS = [(s, "turn+") for s in STRATEGY_NAMES]  # the same turn the other way, for the symmetry test


@pytest.fixture(scope="session")
def spine_runs(shipped_runs: Path) -> dict[tuple[str, str], RunOutcome]:
    def command(gait: str) -> tuple[float, float]:
        return (0.3, 0.5) if gait == "turn+" else COMMANDS[gait]

    cases = CASES + LEFT_TURNS
    configs = [
        RunConfig.create(gait=g.rstrip("+"), strategy=s, cmd_vx=command(g)[0], cmd_wz=command(g)[1], duration=10.0)
        for s, g in cases
    ]
    report = run_batch(configs, shipped_runs / "runs", workers=2, desc="spine runs")
    return {case: outcome for case, outcome in zip(cases, report.outcomes, strict=True)}


@pytest.mark.slow
@pytest.mark.parametrize(("strategy", "gait"), CASES)
def test_strategy_runs_ten_seconds_with_its_spine_moving(
    spine_runs: dict[tuple[str, str], RunOutcome], strategy: str, gait: str
) -> None:
    outcome = spine_runs[(strategy, gait)]
    assert outcome.error is None
    assert outcome.meta["stable"], f"{outcome.meta['unstable_reason']}: {outcome.meta['unstable_detail']}"
    log = read_run(Path(outcome.run_dir)).timeseries
    assert log["t"].iloc[-1] == pytest.approx(10.0, abs=0.01)
    spine = np.degrees(log[[f"q_{j}" for j in SPINE_JOINTS]].to_numpy())
    spine_range = spine.max(axis=0) - spine.min(axis=0)
    if strategy == "fixed":
        assert np.all(spine_range == 0.0) and np.all(log["power_spine"] == 0.0)
    else:
        assert spine_range.max() > 0.5, f"spine range {spine_range} deg"
        assert log["power_spine"].mean() > 0.0
    vx, wz = COMMANDS[gait]
    assert outcome.meta["mean_vx"] == pytest.approx(vx, rel=0.25)
    if wz:
        assert outcome.meta["mean_wz"] == pytest.approx(wz, rel=0.25)
    assert math.isfinite(outcome.meta["cot"]) and outcome.meta["cot"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("gait", ["walk", "trot"])
def test_footfall_plots_of_a_real_run(spine_runs: dict[tuple[str, str], RunOutcome], gait: str, tmp_path: Path) -> None:
    run_dir = Path(shutil.copytree(spine_runs[("foot", gait)].run_dir, tmp_path / gait))  # the plots go beside it
    paths = save_footfall_plots(run_dir)
    assert [p.name for p in paths] == ["hildebrand.png", "footfall.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in paths)
    run = read_run(run_dir)
    steady = run.timeseries[run.timeseries.t >= run.meta["steady_start"]]
    footfall = analyse_footfall(steady.phase.to_numpy(), steady[[f"contact_{leg}" for leg in LEGS]].to_numpy(bool))
    gait_spec = load_gait(gait)
    np.testing.assert_allclose(footfall.duty, gait_spec.duty_at(COMMANDS[gait][0]), atol=0.15)
    assert footfall.touchdown_order() == gait_spec.touchdown_order()


@pytest.mark.slow
@pytest.mark.parametrize("strategy", STRATEGY_NAMES)
def test_turning_costs_the_same_either_way(spine_runs: dict[tuple[str, str], RunOutcome], strategy: str) -> None:
    """|CoT(+0.5) - CoT(-0.5)| / mean <= 10 % (on main the fixed spine cost 2.83 one way and 1.95 the other)."""
    right, left = spine_runs[(strategy, "turn")].meta, spine_runs[(strategy, "turn+")].meta
    assert right["stable"] and left["stable"]
    assert (right["cmd_wz"], left["cmd_wz"]) == (-0.5, 0.5)
    assert abs(left["cot"] - right["cot"]) / (0.5 * (left["cot"] + right["cot"])) <= 0.10
