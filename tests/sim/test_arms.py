"""The original arm's biases one by one, the stability verdicts and the commanded path, by hand."""

from __future__ import annotations

import copy
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sim.control.kinematics import composite_body
from sim.control.model import load_robot
from sim.control.state import RobotState
from sim.control.strategies import load_strategy
from sim.physics.world import World
from sim.runs.arms import ORIGINAL_HEAD_COM_M, get_arm, physics_model
from sim.runs.run import RunConfig, simulate
from sim.runs.stability import judge, path_error
from spinestudy.errors import SpineStudyError

MODEL = load_robot()


def test_head_slip_inflates_roll_and_pitch_inertia_as_in_the_original_urdf() -> None:
    slipped = physics_model(MODEL, "original")
    assert physics_model(MODEL, "none") is MODEL
    assert tuple(slipped.links["head"].com) == ORIGINAL_HEAD_COM_M
    inertia = composite_body(slipped, np.zeros(16))[2]
    # the original URDF with the head: DART's Ixx/Iyy/Izz become 0.197/0.260/0.129
    np.testing.assert_allclose(np.diag(inertia), [0.1971, 0.2605, 0.1290], atol=5e-4)
    assert slipped.total_mass == MODEL.total_mass


def test_the_world_simulates_the_slipped_head() -> None:
    """The free joint's rotational block of DART's mass matrix grows by m r² = 1.178e-4 kg x (32.37 m)² = 0.1234."""
    worlds = [
        World(model, [0.0, 0.0, 1.0], MODEL.standing_pose()) for model in (MODEL, physics_model(MODEL, "original"))
    ]
    pitch = [w._robot.getMassMatrix()[1, 1] for w in worlds]
    head = MODEL.links["head"].mass
    assert pitch[1] - pitch[0] == pytest.approx(head * (32.368**2 + 0.023956**2) - head * 0.03407**2, rel=0.02)


def _state(feet_body: np.ndarray) -> RobotState:
    return RobotState(
        t=0.0, base_pos=np.zeros(3), base_rot=np.eye(3), base_vel=np.zeros(3), base_omega=np.zeros(3),
        q=np.zeros(16), dq=np.zeros(16), contacts=np.ones(4, bool), grf=np.zeros((4, 3)), foot_pos=feet_body,
    )  # fmt: skip


def test_foot_pitch_target_mean_offset_or_the_originals_largest_x() -> None:
    neutral = np.array([[0.114, 0.134, -0.2], [0.114, -0.134, -0.2], [-0.174, 0.134, -0.2], [-0.174, -0.134, -0.2]])
    feet = neutral + np.array([[0.03, 0, 0], [-0.01, 0, 0], [0.02, 0, 0], [-0.04, 0, 0]])
    ours = load_strategy("foot", "walk").command(0.0, _state(feet), feet, neutral).target
    original = (
        load_strategy("foot", "walk", options=get_arm("original").strategy)
        .command(0.0, _state(feet), feet, neutral)
        .target
    )
    # walk gains 1 rad/m: ours the mean offset from neutral, the original max(x_L, x_R) in the chassis frame
    assert (ours[0], ours[2]) == (pytest.approx(0.01), pytest.approx(-0.01))
    assert (original[0], original[2]) == (pytest.approx(0.144), pytest.approx(-0.154))
    np.testing.assert_allclose(ours[[1, 3]], original[[1, 3]])  # yaw is untouched


def test_the_original_arm_runs_the_codes_trot_timing() -> None:
    assert RunConfig.create(gait="trot", cmd_vx=0.6).timing == "original-code"
    assert RunConfig.create(gait="trot", cmd_vx=0.6, timing="paper-table").params["gait"]["swing_s"] == 0.1
    forced = RunConfig.create(gait="trot", cmd_vx=0.6, timing="paper-table", arm="original")
    assert forced.timing == "original-code" and forced.params["gait"]["swing_ratio"] == 0.52
    assert RunConfig.create(gait="walk", cmd_vx=0.3, arm="original").timing is None
    assert get_arm("original").cot_from_start and not get_arm("none").cot_from_start
    with pytest.raises(SpineStudyError, match="unknown arm 'paper'; valid arms: none, original"):
        RunConfig.create(gait="walk", arm="paper")
    with pytest.raises(SpineStudyError, match="gait 'walk' has a single timing"):
        RunConfig.create(gait="walk", timing="paper-table")


def test_commanded_path_by_hand() -> None:
    # 1 s at 0.5 m/s straight, then a quarter turn (pi/2 rad/s for 1 s) at 0.5 m/s: a quarter circle of
    # radius 0.5 / (pi/2) = 0.3183 m ending at (0.5 + 0.3183, 0.3183)
    dt = 0.005
    t = np.arange(0.0, 2.0 + dt / 2, dt)
    wz = np.where(t < 1.0 - 1e-9, 0.0, math.pi / 2)
    wz[-1] = 0.0
    vx = np.full_like(t, 0.5)
    radius = 0.5 / (math.pi / 2)
    on_path = np.array([0.5 + radius, radius])
    xy = np.tile(on_path, (len(t), 1))
    xy[0] = 0.0
    error = path_error(t, xy, 0.0, vx, wz)
    assert error[-1] == pytest.approx(0.0, abs=1e-4)
    assert error[0] == 0.0 and error[len(t) // 2] == pytest.approx(np.hypot(radius, radius), abs=1e-3)


@pytest.mark.parametrize(
    ("args", "kind", "words"),
    [
        (("base height 0.08 m below 0.1 m", 0.01, 0.3, 0.0, 0.3, 0.0), "fell", "base height"),
        ((None, 0.21, 0.3, 0.0, 0.3, 0.0), "off-path", "0.210 m from the commanded path"),
        ((None, 0.1, 1.8, 0.0, 1.52, 0.0), "too-slow", "1.520 m/s is below 85% of the 1.8 m/s"),
        ((None, 0.1, 0.3, -0.5, 0.3, -0.39), "yaw-rate-error", "22% off the -0.5 rad/s"),
    ],
)
def test_each_unstable_reason(args: tuple, kind: str, words: str) -> None:
    verdict = judge(*args)
    assert verdict is not None and verdict.kind == kind and words in verdict.detail


def test_a_run_within_every_band_is_stable() -> None:
    assert judge(None, 0.2, 1.8, 0.0, 0.85 * 1.8 + 1e-9, 0.0) is None  # the bands' edges still pass
    assert judge(None, 0.05, 0.3, -0.5, 0.3, -0.4) is None  # 20 % off
    assert judge(None, 0.05, -0.3, 0.0, -0.29, 0.0) is None  # backwards, at 97 %
    assert judge(None, 0.05, 0.3, 0.0, None, None) is None  # the command was never reached: nothing to judge


def test_the_study_file_can_film_the_original_arm() -> None:
    from render.stimuli import run_configs
    from spinestudy.study import load_study

    study = load_study(Path("data/study.toml"))
    assert study.study.arm == "none" and {c.arm for c in run_configs(study).values()} == {"none"}
    original = run_configs(study.with_study(arm="original"))
    assert {c.arm for c in original.values()} == {"original"}
    assert original[("trot", "fixed")].timing == "original-code"


@pytest.mark.slow
def test_the_original_swing_pd_costs_more_in_the_trot(tmp_path: Path) -> None:
    """The original code's soft, undamped-looking swing PD (5.5 e − 0.02 q̇ on every joint, nothing fed forward)
    against the inertia-shaped one: a 4 s trot at 0.6 m/s costs 2.7 % more (10 s, original arm: +4.4 %)."""
    base = RunConfig.create(gait="trot", cmd_vx=0.6, duration=4.0)
    original = copy.deepcopy(base.params)
    original["locomotion"]["swing_pd"]["law"] = "original"
    inertia_cot = simulate(base, tmp_path / "inertia").cot
    original_cot = simulate(replace(base, params=original), tmp_path / "original").cot
    assert inertia_cot is not None and original_cot is not None
    assert 1.01 < original_cot / inertia_cot < 1.05
