"""Walk, trot and turn in DART with the fixed spine: 10 s from standing, one run per gait (the shipped
study's baseline runs, `shipped_runs`, made once per session).

Each run starts standing, ramps the command up (0.5 m/s^2, 1 rad/s^2) and is judged in the
steady window, from the end of the ramp plus one gait cycle to the end.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sim.control.gait import GaitSpec, load_gait
from sim.control.model import ACTUATED, LEGS, load_robot
from sim.experiments.batch import run_batch
from sim.runs.footfall import analyse_footfall
from sim.runs.run import RunConfig
from sim.runs.runlog import RunMeta

pytestmark = pytest.mark.slow


@dataclass(frozen=True)
class GaitRun:
    gait: GaitSpec
    vx: float
    wz: float
    meta: RunMeta
    table: pd.DataFrame  # whole run
    steady: pd.DataFrame  # steady window


def _run(shipped_runs: Path, gait: str, vx: float, wz: float) -> GaitRun:
    config = RunConfig.create(gait=gait, strategy="fixed", cmd_vx=vx, cmd_wz=wz, duration=10.0)
    (outcome,) = run_batch([config], shipped_runs / "runs", workers=1).outcomes
    assert outcome.meta is not None, outcome.error
    table = pd.read_csv(outcome.run_dir / "timeseries.csv")
    spec = load_gait(gait)
    start = max(abs(vx) / 0.5, abs(wz) / 1.0) + spec.cycle_at(vx)
    return GaitRun(spec, vx, wz, outcome.meta, table, table[table["t"] >= start])


@pytest.fixture(scope="module")
def walk(shipped_runs: Path) -> GaitRun:
    return _run(shipped_runs, "walk", 0.3, 0.0)


@pytest.fixture(scope="module")
def trot(shipped_runs: Path) -> GaitRun:
    return _run(shipped_runs, "trot", 0.6, 0.0)


@pytest.fixture(scope="module")
def turn(shipped_runs: Path) -> GaitRun:
    return _run(shipped_runs, "turn", 0.3, -0.5)


def _forward_speed(window: pd.DataFrame) -> float:
    yaw = window["base_yaw"].to_numpy()
    return float(np.mean(window["base_vx"] * np.cos(yaw) + window["base_vy"] * np.sin(yaw)))


def _check_footfall(run: GaitRun) -> None:
    contacts = run.steady[[f"contact_{leg}" for leg in LEGS]].to_numpy() > 0.5
    footfall = analyse_footfall(run.steady["phase"].to_numpy(), contacts)
    duty = run.gait.duty_at(run.vx)
    assert footfall.cycles >= 10
    np.testing.assert_allclose(footfall.duty, duty, atol=0.15)
    # each foot lands within 0.1 cycle of its commanded touchdown phase (1 - psi), every cycle alike
    commanded = (1.0 - np.asarray(run.gait.offsets)) % 1.0
    error = (footfall.touchdown_phase_mean - commanded + 0.5) % 1.0 - 0.5
    assert np.all(np.abs(error) < 0.1), error
    assert np.all(footfall.touchdown_phase_std < 0.05)
    # and in the commanded order (legs the gait lands together may come in either order)
    measured = commanded + error  # unwrapped next to the commanded phase
    assert np.all(np.diff(commanded[np.argsort(measured)]) >= 0), measured


def _check_physical(run: GaitRun) -> None:
    """The base moved only as its own velocity says (no pose set after t = 0) under bounded torques."""
    t = run.table["t"].to_numpy()
    for axis in ("x", "y"):
        travelled = run.table[f"base_{axis}"].iloc[-1] - run.table[f"base_{axis}"].iloc[0]
        integrated = np.trapezoid(run.table[f"base_v{axis}"].to_numpy(), t)
        assert travelled == pytest.approx(integrated, abs=0.02)
    taus = run.table[[c for c in run.table.columns if c.startswith("tau_")]].abs().max()
    limits = dict(zip([f"tau_{name}" for name in ACTUATED], load_robot().effort_limits, strict=True))
    assert all(taus[name] <= limits[name] + 1e-9 for name in taus.index)
    assert taus.filter(like="_knee").min() > 0.1  # the legs really work
    assert run.steady["base_z"].between(0.19, 0.25).all()


def test_walk_at_0_3_keeps_its_speed_and_footfalls(walk: GaitRun) -> None:
    assert walk.meta["stable"]
    assert _forward_speed(walk.steady) == pytest.approx(0.3, rel=0.15)
    assert walk.gait.touchdown_order() == ("fl", "rl", "fr", "rr")
    _check_footfall(walk)
    _check_physical(walk)


def test_trot_at_0_6_keeps_its_speed_and_footfalls(trot: GaitRun) -> None:
    assert trot.meta["stable"]
    assert _forward_speed(trot.steady) == pytest.approx(0.6, rel=0.15)
    _check_footfall(trot)
    _check_physical(trot)


def test_turn_at_0_3_and_minus_0_5_follows_the_arc(turn: GaitRun) -> None:
    assert turn.meta["stable"]
    assert float(turn.steady["base_wz"].mean()) == pytest.approx(-0.5, rel=0.2)
    assert _forward_speed(turn.steady) == pytest.approx(0.3, rel=0.2)
    # the heading turned clockwise by about 0.5 rad/s over the run, ramp included
    yaw = np.unwrap(turn.table["base_yaw"].to_numpy())
    assert yaw[-1] - yaw[0] == pytest.approx(-0.5 * (10.0 - 0.25), rel=0.1)
    _check_footfall(turn)
    _check_physical(turn)


def test_commands_ramp_at_the_stated_rates(trot: GaitRun, turn: GaitRun) -> None:
    t = trot.table["t"].to_numpy()
    np.testing.assert_allclose(trot.table["cmd_vx"], np.minimum(0.5 * (t - t[0]), 0.6), atol=0.006)
    t = turn.table["t"].to_numpy()
    np.testing.assert_allclose(turn.table["cmd_wz"], -np.minimum(1.0 * (t - t[0]), 0.5), atol=0.006)
