"""The search cost's terms on run logs built by hand."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from sim.control.model import LEGS, SPINE_JOINTS
from sim.runs.search_cost import CostTerms, CostWeights, commanded_path, cost_terms

DT = 0.005


def straight_log(seconds: float = 4.0, vx: float = 0.3) -> pd.DataFrame:
    """A base moving exactly as commanded, level, feet stepping in place in the base frame."""
    t = np.arange(0.0, seconds, DT)
    n = len(t)
    log = pd.DataFrame({"t": t, "cmd_vx": vx, "cmd_wz": 0.0, "phase": np.mod(t / 0.4, 1.0)})
    log["base_x"], log["base_y"], log["base_z"] = vx * t, 0.0, 0.22
    for axis in ("roll", "pitch", "yaw"):
        log[f"base_{axis}"] = 0.0
    log["base_vx"], log["base_vy"], log["base_vz"] = vx, 0.0, 0.0
    log["base_wx"], log["base_wy"], log["base_wz"] = 0.0, 0.0, 0.0
    cycle = np.floor(t / 0.4).astype(int)
    for i, leg in enumerate(LEGS):
        stance = np.mod(t / 0.4 + 0.25 * i, 1.0) < 0.75
        log[f"contact_{leg}"] = stance.astype(int)
        # touchdown x alternates ±1 cm between cycles: std 1 cm
        log[f"foot_{leg}_x"] = log["base_x"] + 0.1 + 0.01 * np.where(cycle % 2 == 0, 1.0, -1.0)
        log[f"foot_{leg}_y"] = 0.1 if leg.endswith("l") else -0.1
        log[f"foot_{leg}_z"] = 0.0
        log[f"grf_{leg}_z"] = np.where(stance, 13.7, 0.0)
    log.loc[log.t < 0.5, "grf_fl_z"] = 100.0  # settling spike: skipped by the peak term
    for j, joint in enumerate(SPINE_JOINTS):
        log[f"q_{joint}"] = 0.05 * np.sin(2 * math.pi * t / 0.4 + j)
    log["power_spine"] = 2.0
    assert len(log) == n
    return log


def test_perfect_tracking_by_hand() -> None:
    log = straight_log()
    spine = log[[f"q_{j}" for j in SPINE_JOINTS]].to_numpy()
    terms = cost_terms(log, spine + 0.01)
    assert terms.pos_err == pytest.approx(0.0, abs=1e-3)  # Euler-integrated command vs exact: < 1 mm
    assert terms.rot_err == pytest.approx(0.0, abs=1e-12)
    assert terms.vel_err == pytest.approx(0.0, abs=1e-12)
    assert terms.omega_err == 0.0
    assert terms.touchdown_std == pytest.approx(4 * 0.01, rel=0.02)  # four feet, std 1 cm each
    assert terms.liftoff_std == pytest.approx(4 * 0.01, rel=0.02)
    assert terms.peak_force == pytest.approx(4 * 13.7)
    assert terms.mean_force == pytest.approx(3 * 13.7 * 0.75 + (13.7 * 0.75 * 3.5 + 100 * 0.5) / 4.0, rel=0.02)
    assert terms.spine_err == pytest.approx(4 * 0.01)
    assert terms.spine_range == pytest.approx(4 * 0.1, rel=1e-3)
    assert terms.spine_power == 2.0


def test_offsets_show_up_in_their_terms() -> None:
    log = straight_log()
    log.loc[log.t >= 2.0, "base_y"] = 0.02  # half the run 2 cm off the path
    log["base_pitch"] = 0.1
    log["base_vx"] += 0.05
    log["base_wz"] = -0.3
    terms = cost_terms(log, np.zeros((len(log), 4)))
    assert terms.pos_err == pytest.approx(0.01, abs=1e-3)
    assert terms.rot_err == pytest.approx(0.1)
    assert terms.vel_err == pytest.approx(0.05)
    assert terms.omega_err == pytest.approx(0.3)


def test_turning_command_is_integrated_along_the_heading() -> None:
    log = straight_log(seconds=2.0)
    log["cmd_wz"] = 0.5
    xy, yaw = commanded_path(log)
    assert yaw[-1] == pytest.approx(0.5 * log.t.iloc[-1], rel=1e-2)
    radius = 0.3 / 0.5
    assert xy[-1, 0] == pytest.approx(radius * math.sin(yaw[-1]), abs=5e-3)
    assert xy[-1, 1] == pytest.approx(radius * (1 - math.cos(yaw[-1])), abs=5e-3)


def test_weighted_sum_by_hand() -> None:
    terms = CostTerms(1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11)
    weights = CostWeights(
        pos_err=50,
        rot_err=50,
        vel_err=50,
        omega_err=10,
        touchdown_std=4,
        liftoff_std=4,
        mean_force=0.1,
        peak_force=1 / 800,
        spine_err=0,
        spine_range=-2,
        spine_power=0.002,
    )
    expected = 50 + 100 + 150 + 40 + 20 + 24 + 0.7 + 0.01 + 0 - 20 + 0.022
    assert terms.weighted(weights) == pytest.approx(expected)


def test_tracking_terms_are_the_mean_of_the_absolute_error() -> None:
    """An oscillation about the command costs its mean |error| (the paper's W1-W4), not |mean error| = 0."""
    log = straight_log()
    t = log["t"].to_numpy()
    wave = np.sin(2 * math.pi * t / 0.4)  # whole periods over the 4 s: mean 0, mean |sin| = 2/pi
    log["base_y"] = 0.02 * wave
    log["base_roll"] = 0.1 * wave
    log["base_vy"] = 0.05 * wave
    log["base_wz"] = 0.3 * wave
    terms = cost_terms(log, np.zeros((len(log), 4)))
    assert terms.pos_err == pytest.approx(0.02 * 2 / math.pi, rel=0.02)
    assert terms.rot_err == pytest.approx(0.1 * 2 / math.pi, rel=0.01)
    assert terms.vel_err == pytest.approx(0.05 * 2 / math.pi, rel=0.01)
    assert terms.omega_err == pytest.approx(0.3 * 2 / math.pi, rel=0.01)
    # mean |(3, 4)| = 5 for a constant offset: the vector's norm, per sample
    log = straight_log()
    log["base_vx"] += 0.03
    log["base_vy"] = 0.04
    assert cost_terms(log, np.zeros((len(log), 4))).vel_err == pytest.approx(0.05)
