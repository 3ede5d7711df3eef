"""Command ramps and the world-frame reference, against hand values."""

import numpy as np
import pytest

from sim.control.reference import CommandedPose, arc, ramp
from sim.control.rotation import rot_z
from tests.sim.reference_impl import horizon_reference


def test_ramps_are_rate_limited_in_both_directions() -> None:
    assert ramp(0.0, 0.6, 0.5, 0.005) == pytest.approx(0.0025)
    assert ramp(0.0, -0.5, 1.0, 0.005) == pytest.approx(-0.005)  # a negative yaw rate ramps too
    assert ramp(0.299, 0.3, 0.5, 0.005) == pytest.approx(0.3)
    value = 0.0
    for _ in range(200):  # 1 s at 200 Hz, 1 rad/s^2 towards -0.5
        value = ramp(value, -0.5, 1.0, 0.005)
    assert value == pytest.approx(-0.5)


def test_arc_follows_the_heading_in_the_world_frame() -> None:
    # heading +90 deg, forward 0.3 m/s for 1 s: +y in the world, not +x
    xy, yaw = arc(np.zeros(2), np.pi / 2, 0.3, 0.0, np.array([1.0]))
    np.testing.assert_allclose(xy[0], [0.0, 0.3], atol=1e-12)
    # a quarter circle of radius 0.3 / 0.5 = 0.6 m turning right from heading 0
    xy, yaw = arc(np.zeros(2), 0.0, 0.3, -0.5, np.array([np.pi]))
    np.testing.assert_allclose(xy[0], [0.6, -0.6], atol=1e-12)
    assert yaw[0] == pytest.approx(-np.pi / 2)


def test_commanded_pose_keeps_a_leash() -> None:
    pose = CommandedPose(np.zeros(2), 0.0, leash_m=0.1, leash_rad=0.2)
    pose.advance(1.0, 0.0, 0.5, base_xy=np.zeros(2), base_yaw=0.5)
    np.testing.assert_allclose(pose.xy, [0.1, 0.0], atol=1e-12)
    assert pose.yaw == pytest.approx(0.3)


def test_horizon_reference_is_level_on_the_arc() -> None:
    pose = CommandedPose(np.array([1.0, 2.0]), np.pi / 2, 0.1, 0.2)
    com = np.array([-0.05, 0.0, -0.04])
    ref = horizon_reference(pose, 0.4, 0.0, 0.22, com, rot_z(np.pi / 2 + 0.1), steps=6, dt=0.08)
    # k = 1: base at (1, 2 + 0.032); COM 5 cm behind along -y; velocity 0.4 along +y
    np.testing.assert_allclose(ref[0, 0:3], [1.0, 2.032 - 0.05, 0.18], atol=1e-12)
    np.testing.assert_allclose(ref[0, 3:6], [0.0, 0.4, 0.0], atol=1e-12)
    np.testing.assert_allclose(ref[0, 6:9], [0.0, 0.0, -0.1], atol=1e-12)  # yaw back by 0.1 rad
    np.testing.assert_allclose(ref[:, 9:12], 0.0)


def test_rotation_error_matches_log_so3_for_a_tilted_body() -> None:
    from sim.control.rotation import log_so3, rpy_to_matrix

    pose = CommandedPose(np.zeros(2), 0.2, 0.1, 0.2)
    now = rpy_to_matrix(0.1, -0.05, 0.3)
    ref = horizon_reference(pose, 0.3, -0.5, 0.22, np.zeros(3), now, steps=6, dt=0.08)
    for k in range(6):
        desired = rot_z(0.2 - 0.5 * 0.08 * (k + 1))
        np.testing.assert_allclose(ref[k, 6:9], log_so3(now.T @ desired), atol=1e-12)
    np.testing.assert_allclose(ref[:, 11], -0.5)
