"""Spine strategies against values worked out by hand, and the strategy file's validation."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sim.control.state import RobotState
from sim.control.strategies import (
    STRATEGY_FILE,
    STRATEGY_NAMES,
    foot_line_angle,
    load_strategy,
    read_strategy_file,
    strategy_params,
)
from sim.experiments.search import ORIGINAL_STRATEGY_FILE
from spinestudy.errors import SpineStudyError

STATE = RobotState(
    t=0.0,
    base_pos=np.array([0.0, 0.0, 0.22]),
    base_rot=np.eye(3),
    base_vel=np.zeros(3),
    base_omega=np.zeros(3),
    q=np.zeros(16),
    dq=np.zeros(16),
    contacts=np.ones(4, dtype=bool),
    grf=np.zeros((4, 3)),
    foot_pos=np.zeros((4, 3)),
)
NEUTRAL = np.array([[0.114, 0.134, -0.22], [0.114, -0.134, -0.22], [-0.174, 0.134, -0.22], [-0.174, -0.134, -0.22]])


def command(name: str, gait: str, phase: float, feet: np.ndarray = NEUTRAL):
    """The command of the original's published parameters (the hand calculations use them; the shipped
    stiffness, foot and time-opt tables are our searches' results)."""
    return load_strategy(name, gait, ORIGINAL_STRATEGY_FILE).command(phase, STATE, feet, NEUTRAL)


def test_every_strategy_has_parameters_for_walk_trot_and_turn() -> None:
    raw = read_strategy_file()
    assert STRATEGY_NAMES == ("fixed", "stiffness", "foot", "time-real", "time-opt")
    for name in STRATEGY_NAMES:
        assert set(raw[name]) == {"walk", "trot", "turn"}


def test_fixed_locks_the_spine_and_commands_nothing() -> None:
    strategy = load_strategy("fixed", "walk")
    assert strategy.locks_spine
    cmd = strategy.command(0.3, STATE, NEUTRAL, NEUTRAL)
    assert not cmd.target.any() and not cmd.kp.any() and not cmd.kd.any()
    assert not any(load_strategy(n, "walk").locks_spine for n in STRATEGY_NAMES if n != "fixed")


def test_stiffness_walk_by_hand() -> None:
    # FP: |4 sin(π/16) + 2|; RP at φ = 0.25: 8 sin(π/2 + 17π/16) + 4 = -3.846 -> abs
    at0 = command("stiffness", "walk", 0.0)
    assert at0.kp[0] == pytest.approx(4 * 0.195090 + 2, abs=1e-5)
    at_quarter = command("stiffness", "walk", 0.25)
    assert at_quarter.kp[0] == pytest.approx(4 * 0.980785 + 2, abs=1e-5)
    assert at_quarter.kp[2] == pytest.approx(3.846282, abs=1e-5)
    assert at_quarter.kp[1] == pytest.approx(2 * math.sin(math.pi / 2 + math.pi) + 2, abs=1e-9)
    np.testing.assert_allclose(at0.kd, [0.6, 1.3, 0.6, 1.3])
    assert not at0.target.any()


def test_turning_uses_the_original_gaits_numbers() -> None:
    """As in the original: stiffness turns with its trot numbers, foot and time-opt with their walk ones."""
    assert strategy_params("stiffness", "turn") == strategy_params("stiffness", "trot")
    assert strategy_params("foot", "turn") == strategy_params("foot", "walk")
    assert strategy_params("time-opt", "turn") == strategy_params("time-opt", "walk")


def test_foot_pitch_follows_the_mean_fore_aft_offset() -> None:
    feet = NEUTRAL.copy()
    feet[0, 0] += 0.04  # FL 4 cm ahead of neutral
    feet[1, 0] += 0.02  # FR 2 cm ahead
    feet[2, 0] -= 0.03  # RL 3 cm behind, RR neutral
    cmd = command("foot", "walk", 0.0, feet)
    assert cmd.target[0] == pytest.approx(1.0 * 0.03)  # gain 1 rad/m x mean 3 cm
    assert cmd.target[2] == pytest.approx(1.0 * -0.015)
    np.testing.assert_allclose(cmd.kp, [32, 4, 64, 4])
    np.testing.assert_allclose(cmd.kd, [0.8, 1.6, 0.8, 1.6])


def test_foot_yaw_is_signed_and_symmetric() -> None:
    # left foot 4 cm ahead of the right: d = (0.04, 0.268), angle = -atan(0.04 / 0.268)
    feet = NEUTRAL.copy()
    feet[0, 0] += 0.04
    left_leads = command("foot", "walk", 0.0, feet)
    assert left_leads.target[1] == pytest.approx(0.25 * -0.148160, abs=1e-6)
    feet = NEUTRAL.copy()
    feet[1, 0] += 0.04
    right_leads = command("foot", "walk", 0.0, feet)
    assert right_leads.target[1] == pytest.approx(-left_leads.target[1])
    # the unsigned angle of the paper has the same magnitude
    d = np.array([0.04, 0.268])
    assert abs(foot_line_angle(np.array([0.04, 0.134]), np.array([0.0, -0.134]))) == pytest.approx(
        math.acos(d[1] / np.linalg.norm(d))
    )
    assert command("foot", "walk", 0.0).target[1] == 0.0


def test_foot_trot_gains() -> None:
    feet = NEUTRAL.copy()
    feet[2, 0] += 0.04  # RL leads RR
    cmd = command("foot", "trot", 0.0, feet)
    assert cmd.target[3] == pytest.approx(0.5 * math.atan2(-0.04, 0.268))
    np.testing.assert_allclose(cmd.kd, [0.1, 1.6, 0.1, 1.6])


def test_time_real_walk_by_hand() -> None:
    # FP: 4° sin(4πφ + 270°); FY: 2.3° sin(2πφ + 241.2°)
    at0 = command("time-real", "walk", 0.0)
    assert at0.target[0] == pytest.approx(math.radians(-4.0))
    assert at0.target[2] == pytest.approx(math.radians(4.0))
    at_eighth = command("time-real", "walk", 0.125)
    assert at_eighth.target[0] == pytest.approx(0.0, abs=1e-12)
    at_quarter = command("time-real", "walk", 0.25)
    assert at_quarter.target[1] == pytest.approx(math.radians(2.3 * -0.481754), abs=1e-7)
    np.testing.assert_allclose(at0.kp, [32, 8, 32, 8])
    np.testing.assert_allclose(at0.kd, [0.6, 0.4, 0.6, 0.4])


@pytest.mark.parametrize("name", ["time-real", "time-opt"])
def test_time_pitch_repeats_twice_per_cycle_and_yaw_once(name: str) -> None:
    a, b = command(name, "trot", 0.1), command(name, "trot", 0.6)
    np.testing.assert_allclose(b.target[[0, 2]], a.target[[0, 2]], atol=1e-12)
    np.testing.assert_allclose(b.target[[1, 3]], -a.target[[1, 3]], atol=1e-12)


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "strategies.toml"
    path.write_text(text)
    return path


def test_unknown_strategy_names_the_valid_ones() -> None:
    with pytest.raises(SpineStudyError, match="unknown strategy 'wiggle'; valid strategies: fixed, stiffness, foot"):
        load_strategy("wiggle", "walk")


def test_unknown_gait_names_the_valid_ones() -> None:
    with pytest.raises(SpineStudyError, match="no parameters for gait 'gallop'; valid gaits: walk, trot, turn"):
        load_strategy("foot", "gallop")


def test_nan_parameter_is_rejected(tmp_path: Path) -> None:
    text = STRATEGY_FILE.read_text().replace("kp = 32.0, kd = 0.8", "kp = nan, kd = 0.8", 1)
    with pytest.raises(SpineStudyError, match=r"foot\.walk: front_pitch\.kp: Input should be a finite number, got nan"):
        load_strategy("fixed", "walk", write(tmp_path, text))


def test_unknown_strategy_section_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(SpineStudyError, match="unknown strategy 'bendy'; valid strategies"):
        read_strategy_file(write(tmp_path, "[bendy.walk]\n"))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[foot.walk]\nfront_pitch = { gain = 1.0, kp = 3.0 }\n", "missing key 'front_pitch.kd'"),
        ("[foot.walk]\nmiddle = { gain = 1.0, kp = 3.0, kd = 1.0 }\n", "unknown key 'middle'"),
        (
            "[time-opt.walk]\nfront_pitch = { amplitude_deg = 1, phase_deg = 0, kp = 3, kd = -1 }\n",
            "front_pitch.kd: Input should be greater than or equal to 0",
        ),
        ("[fixed.walk]\nfront_pitch = { kp = 1 }\n", "fixed.walk: unknown key 'front_pitch'"),
        (
            "[foot.walk]\nfront_pitch = { gain = '1', kp = 3.0, kd = 1.0 }\n",
            "front_pitch.gain: Input should be a valid number",
        ),
        ("[foot\n", "not valid TOML"),
    ],
)
def test_malformed_strategy_file_is_rejected(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(SpineStudyError, match=message):
        read_strategy_file(write(tmp_path, text))


def test_missing_strategy_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(SpineStudyError, match="cannot read strategy file"):
        load_strategy("foot", "walk", tmp_path / "nope.toml")
