"""The motor power model and CoT against hand calculations."""

import math

import numpy as np
import pytest

from sim.control.model import ACTUATED
from sim.runs.energy import MOTOR_KV_RAD_S_PER_V, cost_of_transport, joint_power, split_power


def test_kv_in_si_units() -> None:
    assert pytest.approx(28.274, abs=1e-3) == MOTOR_KV_RAD_S_PER_V


def test_a_knee_holding_one_newton_metre_still() -> None:
    # knee: N = 16 -> I = 1 * 28.274 / 16 = 1.76715 A; P = 1.76715^2 * 0.27 = 0.84316 W; no motion
    tau = np.zeros(16)
    tau[ACTUATED.index("fl_knee")] = 1.0
    power = joint_power(tau, np.zeros(16))
    assert power[ACTUATED.index("fl_knee")] == pytest.approx(0.84316, abs=1e-5)
    assert power.sum() == pytest.approx(0.84316, abs=1e-5)


def test_a_moving_yaw_joint_adds_shaft_power_whatever_the_sign() -> None:
    # spine yaw: N = 9 -> I = -0.5 * 28.274 / 9 = -1.5708 A; I^2 R = 0.66620 W; |tau dq| = 0.5 * 3 = 1.5 W
    i = ACTUATED.index("spine_front_yaw")
    tau, dq = np.zeros(16), np.zeros(16)
    tau[i], dq[i] = -0.5, 3.0
    assert joint_power(tau, dq)[i] == pytest.approx(0.66620 + 1.5, abs=1e-5)


def test_power_splits_into_spine_and_legs() -> None:
    power = np.arange(16.0)
    total, spine, legs = split_power(power)
    assert (spine, legs, total) == (0 + 1 + 2 + 3, sum(range(4, 16)), sum(range(16)))
    rows = np.vstack([power, 2 * power])
    np.testing.assert_allclose(split_power(rows)[1], [6.0, 12.0])


def test_cost_of_transport_divides_mean_power_by_weight_and_speed() -> None:
    # mean 41.02 W at 0.5 m/s for 4.182187 kg: 41.02 / (4.182187 * 9.81 * 0.5) = 1.99965
    power = np.array([40.02, 42.02])
    assert cost_of_transport(power, 4.182187, 0.5) == pytest.approx(41.02 / (4.182187 * 9.81 * 0.5))
    assert cost_of_transport(power, 4.182187, 0.5) == pytest.approx(1.99965, abs=1e-5)
    assert cost_of_transport(power, 4.182187, 0.0) is None
    assert math.isclose(cost_of_transport(power, 4.182187, -0.5), cost_of_transport(power, 4.182187, 0.5))
