"""Bezier end points, lift height and Raibert foothold against hand values."""

import numpy as np
import pytest

from sim.control.swing import BaseVelocity, SwingParams, bezier, plan_footholds_kernel, raibert_offset
from tests.sim.reference_impl import foothold_offset

PARAMS = SwingParams(lift_m=(0.03, 0.05), raibert_gain_s=0.101, clip_m=(0.055, 0.015), touchdown_depth_m=0.0)
START = np.array([0.1, 0.2, 0.0])
END = np.array([0.2, 0.25, 0.0])


def test_swing_starts_at_liftoff_and_ends_at_the_foothold_at_rest() -> None:
    p0, v0 = bezier(START, END, 0.0, PARAMS)
    p1, v1 = bezier(START, END, 1.0, PARAMS)
    np.testing.assert_allclose(p0, START)
    np.testing.assert_allclose(p1, END)
    np.testing.assert_allclose(v0, [0.0, 0.0, 4 * 0.03])  # lifts straight up: P1 = P0 + (0, 0, 0.03)
    np.testing.assert_allclose(v1, 0.0, atol=1e-12)  # lands at rest: P3 = P4


def test_lift_peaks_at_the_hand_value() -> None:
    # z(s) = 4 s (1-s)^3 0.03 + 6 s^2 (1-s)^2 0.05; at s = 0.41 that is 0.02766
    z = [bezier(START, END, s, PARAMS)[0][2] for s in np.linspace(0, 1, 1001)]
    assert max(z) == pytest.approx(0.0277, abs=2e-4)
    assert np.argmax(z) / 1000 == pytest.approx(0.41, abs=0.02)


def test_derivative_matches_a_finite_difference() -> None:
    s, h = 0.3, 1e-6
    p_plus, _ = bezier(START, END, s + h, PARAMS)
    p_minus, _ = bezier(START, END, s - h, PARAMS)
    np.testing.assert_allclose(bezier(START, END, s, PARAMS)[1], (p_plus - p_minus) / (2 * h), rtol=1e-6)


def test_foothold_offset_raibert_and_clip() -> None:
    # on command at 0.3 m/s, 0.3 s stance: half a stance ahead, 0.045 m
    np.testing.assert_allclose(foothold_offset(np.array([0.3, 0.0]), np.array([0.3, 0.0]), 0.3, PARAMS), [0.045, 0.0])
    # 0.1 m/s too fast sideways: K * 0.1 = 0.0101 m
    np.testing.assert_allclose(foothold_offset(np.array([0.0, 0.1]), np.zeros(2), 0.3, PARAMS), [0.0, 0.0101])
    # far too fast: clipped to (0.055, 0.015)
    np.testing.assert_allclose(foothold_offset(np.array([2.0, -1.0]), np.zeros(2), 0.3, PARAMS), [0.055, -0.015])


@pytest.mark.parametrize(
    ("v", "v_cmd"), [((0.3, 0.0), (0.3, 0.0)), ((0.0, 0.1), (0.0, 0.0)), ((2.0, -1.0), (0.0, 0.0))]
)
def test_the_planner_kernel_offsets_as_the_numpy_reference(v: tuple[float, float], v_cmd: tuple[float, float]) -> None:
    k, clips = PARAMS.raibert_gain_s, PARAMS.clip_m
    kernel = [raibert_offset(v[i], v_cmd[i], 0.3, k, clips[i]) for i in range(2)]
    np.testing.assert_array_equal(kernel, foothold_offset(v, v_cmd, 0.3, PARAMS))


def test_footholds_of_the_swing_legs_by_hand() -> None:
    footholds = np.full((4, 3), 9.0)
    swinging = np.array([True, False, False, True])
    neutral = np.array([[0.2, 0.1, -0.2], [0.2, -0.1, -0.2], [-0.2, 0.1, -0.2], [-0.2, -0.1, -0.2]])
    liftoff = np.array([[0.0, 0.0, 0.01]] * 4)
    # heading 90 deg, moving at the commanded 0.3 m/s along +y; 0.1 s to touchdown; stance 0.3 s
    base = BaseVelocity(np.array([1.0, 2.0, 0.2]), np.array([0.0, 0.3, 0.0]), 0.0)
    plan = PARAMS.foothold_plan(yaw=np.pi / 2, vx=0.3, wz=0.0, stance_s=0.3)
    plan_footholds_kernel(footholds, swinging, np.full(4, 0.1), liftoff, neutral, base, plan)
    # offset: 0.101 (0.3 - 0.3) + 0.5 * 0.3 * 0.3 = 0.045 forward; hip at (1, 2.03) + Rz(90) (n + offset)
    np.testing.assert_allclose(footholds[0], [1.0 - 0.1, 2.03 + 0.245, 0.01], atol=1e-12)
    np.testing.assert_allclose(footholds[3], [1.0 + 0.1, 2.03 - 0.155, 0.01], atol=1e-12)
    np.testing.assert_array_equal(footholds[[1, 2]], 9.0)  # stance legs keep theirs
