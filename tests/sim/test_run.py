"""RunConfig validation and digest, fall detection, and the steady-window summary."""

import copy
import math
from pathlib import Path

import numpy as np
import pytest

from sim.control.model import load_robot
from sim.control.rotation import rpy_to_matrix
from sim.control.state import RobotState
from sim.control.strategies import strategy_params
from sim.runs.run import RunConfig, controller_params, fall_reason, sim_source_digest, simulate, start_height
from sim.runs.runlog import read_run
from spinestudy.errors import SpineStudyError


def _state(z: float, roll: float = 0.0, pitch: float = 0.0) -> RobotState:
    return RobotState(
        t=1.0, base_pos=np.array([0.0, 0.0, z]), base_rot=rpy_to_matrix(roll, pitch, 0.0),
        base_vel=np.zeros(3), base_omega=np.zeros(3), q=np.zeros(16), dq=np.zeros(16),
        contacts=np.ones(4, bool), grf=np.zeros((4, 3)), foot_pos=np.zeros((4, 3)),
    )  # fmt: skip


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"gait": "gallop"}, "unknown gait 'gallop'; valid gaits: stand, "),
        ({"gait": "stand", "duration": -1.0}, r"duration must be in \(0, 600\] s"),
        ({"gait": "walk", "cmd_vx": math.nan}, "cmd_vx must be a finite number"),
        ({"gait": "walk", "cmd_wz": math.inf}, "cmd_wz must be a finite number"),
        ({"gait": "walk", "strategy": "wiggle"}, "unknown strategy 'wiggle'"),
        ({"gait": "stand", "cmd_vx": 0.3}, "gait 'stand' holds still"),
        ({"gait": "limp", "cmd_wz": 0.5}, "gait 'limp' holds still"),
    ],
)
def test_bad_configs_are_rejected(kwargs: dict, message: str) -> None:
    with pytest.raises(SpineStudyError, match=message):
        RunConfig.create(**kwargs)


def test_walk_config_records_the_packaged_strategy_parameters() -> None:
    config = RunConfig.create(gait="walk", strategy="stiffness", cmd_vx=0.3)
    assert config.strategy_params == strategy_params("stiffness", "walk")
    assert set(config.strategy_params) == {"front_pitch", "front_yaw", "rear_pitch", "rear_yaw"}
    assert RunConfig.create(gait="walk", strategy="fixed", cmd_vx=0.3).strategy_params == {}


def test_digest_is_stable_and_changes_with_any_parameter() -> None:
    a = RunConfig.create(gait="walk", strategy="stiffness", cmd_vx=0.3)
    assert a.digest() == RunConfig.create(gait="walk", strategy="stiffness", cmd_vx=0.3).digest()
    params = copy.deepcopy(a.strategy_params)
    params["front_pitch"]["kd"] = 0.61
    changed = [
        RunConfig.create(gait="walk", strategy="stiffness", cmd_vx=0.35),
        RunConfig.create(gait="walk", strategy="stiffness", cmd_vx=0.3, seed=1),
        RunConfig.create(gait="walk", strategy="stiffness", cmd_vx=0.3, strategy_params=params),
        RunConfig.create(gait="trot", strategy="stiffness", cmd_vx=0.3),
    ]
    assert len({a.digest(), *(c.digest() for c in changed)}) == 5
    assert a.to_dict()["robot_sha256"] and a.to_dict()["cmd_vx"] == 0.3


def test_digest_changes_with_the_sim_code(monkeypatch: pytest.MonkeyPatch) -> None:
    config = RunConfig.create(gait="walk", strategy="fixed", cmd_vx=0.3)
    assert config.to_dict()["sim_source_sha256"] == sim_source_digest()
    before = config.digest()
    real = sim_source_digest()
    monkeypatch.setattr("sim.runs.run.sim_source_digest", lambda: real[:-1] + ("0" if real[-1] != "0" else "1"))
    assert config.digest() != before


def test_fall_rules() -> None:
    assert fall_reason(_state(0.22), body_on_ground=False) is None
    assert "below 0.1 m" in fall_reason(_state(0.09), body_on_ground=False)
    assert "tilted" in fall_reason(_state(0.22, roll=math.radians(61)), body_on_ground=False)
    assert "tilted" in fall_reason(_state(0.22, pitch=math.radians(-61)), body_on_ground=False)
    assert fall_reason(_state(0.22, pitch=math.radians(59)), body_on_ground=False) is None
    assert fall_reason(_state(0.22), body_on_ground=True) == "the body touched the ground"


def test_the_robot_starts_at_most_3_cm_above_the_ground() -> None:
    robot = load_robot()
    lowest_foot = start_height(robot) + robot.foot_positions(np.eye(4), robot.standing_pose())[:, 2].min()
    assert 0.0 < lowest_foot - robot.foot_radius <= 0.03


def test_a_robot_without_gains_falls_and_the_log_is_kept(tmp_path: Path) -> None:
    """No posture control: the robot collapses, the run stops there, is marked unstable and kept."""
    params = copy.deepcopy(controller_params("stand"))
    params["joint"] = {"kp": dict.fromkeys(params["joint"]["kp"], 0.0), "kd": dict.fromkeys(params["joint"]["kd"], 0.0)}
    params["base"] = {k: [0.0, 0.0, 0.0] for k in params["base"]}
    config = RunConfig.create(gait="stand", strategy="stiffness", duration=3.0, params=params)
    summary = simulate(config, tmp_path / "fall")
    assert not summary.stable
    assert 0.0 < summary.fall_time < 3.0
    run = read_run(tmp_path / "fall")
    assert run.meta["stable"] is False and run.meta["fall_reason"]
    assert run.meta["fall_time"] == pytest.approx(run.timeseries["t"].iloc[-1])
    assert run.meta["cot"] is None
