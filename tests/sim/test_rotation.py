"""SO(3) helpers against hand-worked rotations."""

import numpy as np
import pytest

from sim.control.rotation import exp_so3, hat, log_so3, matrix_to_rpy, rpy_to_matrix, transform, vee


def test_hat_is_the_cross_product_and_vee_inverts_it() -> None:
    w, v = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.4, -1.0])
    np.testing.assert_allclose(hat(w) @ v, np.cross(w, v))
    np.testing.assert_allclose(vee(hat(w)), w)


def test_exp_of_a_quarter_turn_about_z_maps_x_to_y() -> None:
    R = exp_so3(np.array([0.0, 0.0, np.pi / 2]))
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("w", [[0.0, 0.0, 0.0], [1e-12, 0.0, 0.0], [0.3, -0.2, 0.9], [0.0, np.pi - 1e-9, 0.0]])
def test_log_inverts_exp(w: list[float]) -> None:
    np.testing.assert_allclose(log_so3(exp_so3(np.array(w))), w, atol=1e-8)


def test_rpy_order_is_z_then_y_then_x() -> None:
    roll, pitch, yaw = 0.1, -0.4, 2.0
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    np.testing.assert_allclose(rpy_to_matrix(roll, pitch, yaw), Rz @ Ry @ Rx)
    np.testing.assert_allclose(matrix_to_rpy(Rz @ Ry @ Rx), [roll, pitch, yaw])


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2])
def test_matrix_to_rpy_survives_gimbal_lock(pitch: float) -> None:
    R = rpy_to_matrix(0.3, pitch, -0.7)
    np.testing.assert_allclose(rpy_to_matrix(*matrix_to_rpy(R)), R, atol=1e-9)


def test_transform_places_rotation_and_translation() -> None:
    T = transform(rpy_to_matrix(0, 0, np.pi / 2), np.array([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(T @ [1.0, 0.0, 0.0, 1.0], [1.0, 3.0, 3.0, 1.0], atol=1e-12)
