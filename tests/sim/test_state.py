"""RobotState frame helpers."""

import numpy as np

from sim.control.rotation import rpy_to_matrix
from sim.control.state import RobotState


def test_feet_in_base_undoes_the_base_pose() -> None:
    R = rpy_to_matrix(0.1, -0.2, 1.0)
    feet_base = np.array([[0.1, 0.1, -0.24], [0.1, -0.1, -0.24], [-0.16, 0.1, -0.24], [-0.16, -0.1, -0.24]])
    base_pos = np.array([0.5, -0.3, 0.22])
    state = RobotState(
        t=0.0,
        base_pos=base_pos,
        base_rot=R,
        base_vel=np.zeros(3),
        base_omega=np.zeros(3),
        q=np.zeros(16),
        dq=np.zeros(16),
        contacts=np.ones(4, bool),
        grf=np.zeros((4, 3)),
        foot_pos=base_pos + feet_base @ R.T,
    )
    np.testing.assert_allclose(state.feet_in_base(), feet_base)
    np.testing.assert_allclose(state.base_pose[:3, 3], base_pos)
    np.testing.assert_allclose(state.base_pose[:3, :3], R)
