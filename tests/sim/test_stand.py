"""Standing: the 10 s stand meets its tolerances, and the stand controller's parts."""

import copy
from pathlib import Path

import numpy as np
import pytest

from sim.control.model import LEGS, SPINE_JOINTS, load_robot
from sim.control.stand import parse_stand_gains, stance_forces, standing_posture
from sim.runs.run import RunConfig, RunSummary, controller_params, simulate
from sim.runs.runlog import read_run
from spinestudy.constants import GRAVITY_MPS2
from spinestudy.errors import SpineStudyError

ROBOT = load_robot()
SETTLED_S = 2.0


@pytest.mark.slow
def test_ten_second_stand_holds_height_and_position(stand_run: RunSummary) -> None:
    log = read_run(stand_run.run_dir).timeseries
    assert stand_run.stable
    assert log["t"].iloc[-1] == pytest.approx(10.0 - 0.005)
    assert log["base_z"].iloc[0] - ROBOT.foot_radius - 0.2428 <= 0.03  # dropped from at most 3 cm
    settled = log[log["t"] >= SETTLED_S]
    height_error = (settled["base_z"] - 0.22).abs().max()
    drift = np.hypot(settled["base_x"] - settled["base_x"].iloc[0], settled["base_y"] - settled["base_y"].iloc[0]).max()
    assert height_error < 0.01
    assert drift < 0.01
    assert settled[["base_roll", "base_pitch"]].abs().max().max() < np.radians(2.0)
    assert settled[[f"contact_{leg}" for leg in LEGS]].to_numpy().all()


@pytest.mark.slow
def test_standing_still_the_logged_vertical_grf_is_plus_m_g_within_2_percent(stand_run: RunSummary) -> None:
    run = read_run(stand_run.run_dir)
    settled = run.timeseries[run.timeseries["t"] >= SETTLED_S]
    total = settled[[f"grf_{leg}_z" for leg in LEGS]].sum(axis=1).to_numpy()
    weight = run.meta["mass"] * GRAVITY_MPS2
    assert weight == pytest.approx(4.182187 * 9.81, rel=1e-6)
    assert np.all(np.abs(total - weight) < 0.02 * weight)
    assert np.all(settled[[f"grf_{leg}_z" for leg in LEGS]].to_numpy() > 0)


@pytest.mark.slow
def test_a_free_spine_stands_too(tmp_path: Path) -> None:
    """With a non-fixed strategy the spine is not locked: the stand controller holds it straight."""
    summary = simulate(RunConfig.create(gait="stand", strategy="stiffness", duration=4.0), tmp_path / "free")
    log = read_run(summary.run_dir).timeseries
    settled = log[log["t"] >= SETTLED_S]
    assert summary.stable
    assert (settled["base_z"] - 0.22).abs().max() < 0.01
    assert settled[[f"q_{j}" for j in SPINE_JOINTS]].abs().max().max() < np.radians(1.0)
    assert settled["power_spine"].mean() > 0.0  # the unlocked spine motors carry load


def test_standing_posture_puts_the_feet_on_the_ground_under_a_level_base() -> None:
    q = standing_posture(ROBOT, 0.22)
    feet = ROBOT.foot_positions(np.eye(4), q)
    np.testing.assert_allclose(feet[:, 2], -(0.22 - 0.015), atol=1e-8)
    np.testing.assert_allclose(feet[:, :2], ROBOT.foot_positions(np.eye(4), ROBOT.standing_pose())[:, :2], atol=1e-8)
    np.testing.assert_allclose(q[:4], 0.0)


def test_stance_forces_carry_the_weight_without_tipping() -> None:
    """Four feet around a COM nearer the rear: the rear feet take more, and the moment is zero."""
    feet = np.array([[0.1, 0.1, 0.0], [0.1, -0.1, 0.0], [-0.16, 0.1, 0.0], [-0.16, -0.1, 0.0]])
    com = np.array([-0.056, 0.0, 0.2])
    weight = 41.0
    f = stance_forces(feet, com, np.array([0.0, 0.0, weight]), np.zeros(3))
    assert f[:, 2].sum() == pytest.approx(weight)
    # vertical moment balance about the COM: f_front * 0.156 = f_rear * 0.104 -> f_front = 0.4 * weight
    assert f[:2, 2].sum() == pytest.approx(0.4 * weight, rel=1e-6)
    np.testing.assert_allclose(np.cross(feet - com, f).sum(axis=0), 0.0, atol=1e-9)


def test_bad_stand_gains_are_rejected_with_the_key() -> None:
    raw = copy.deepcopy(controller_params("stand"))
    raw["height_m"] = 0.5
    with pytest.raises(SpineStudyError, match=r"stand.toml: height_m: Input should be less than 0\.3"):
        parse_stand_gains(raw, "stand.toml")
    raw = copy.deepcopy(controller_params("stand"))
    raw["base"]["kp_pos"] = [1.0, -2.0, 3.0]
    with pytest.raises(SpineStudyError, match=r"base\.kp_pos\.1: Input should be greater than or equal to 0"):
        parse_stand_gains(raw, "stand.toml")
    raw = copy.deepcopy(controller_params("stand"))
    raw["joint"]["kp"] = {"spine": 1.0}
    with pytest.raises(SpineStudyError, match=r"missing key 'joint\.kp\.roll'"):
        parse_stand_gains(raw, "stand.toml")
