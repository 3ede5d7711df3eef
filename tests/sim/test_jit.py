"""The compiled helpers against numpy, and the kernels' on-disk cache (the start-up cost of every process)."""

import numpy as np
from numba.core.caching import NullCache

from sim.control import gait, kinematics, locomotion_parts, mpc, reference, rotation, swing
from sim.control.rotation import exp_so3, hat, hat_kernel, matmul3, matmul3_into, matvec3
from sim.physics import world

RNG = np.random.default_rng(3)


def test_small_products_match_numpy() -> None:
    a, b, v = RNG.normal(size=(3, 3)), RNG.normal(size=(3, 3)), RNG.normal(size=3)
    np.testing.assert_allclose(matmul3(a, b), a @ b, rtol=1e-14)
    out = np.empty((3, 3))
    matmul3_into(a, b, out)
    np.testing.assert_allclose(out, a @ b, rtol=1e-14)
    np.testing.assert_allclose(matvec3(a, v), a @ v, rtol=1e-14)
    np.testing.assert_array_equal(hat_kernel(v), hat(v))


def test_controller_kernels_are_cached_on_disk() -> None:
    kernels = (
        kinematics._leg_kinematics, mpc.condensed_qp_kernel, mpc.com_motion, reference.horizon_reference_kernel,
        gait.contact_schedule_kernel, swing.bezier_kernel, swing.plan_footholds_kernel, kinematics.leg_inverse,
        rotation.solve3_into, rotation.cross3_into, mpc.continuous_model_kernel,
        locomotion_parts._track, locomotion_parts._legs_in_gait, locomotion_parts._trunk_motion,
        locomotion_parts._spine_torques, locomotion_parts._inertial, kinematics.stance_torques_kernel, world._saturate,
        locomotion_parts._plan_swing, locomotion_parts._swing_legs, locomotion_parts._swing_leg,
        locomotion_parts._carried_at, locomotion_parts._stance_qp, kinematics._leg_axes,
    )  # fmt: skip
    for dispatcher in kernels:
        assert not isinstance(dispatcher._cache, NullCache), dispatcher.py_func.__name__


def test_the_trunk_attitude_is_exp_so3_of_the_spine_share() -> None:
    """The MPC's trunk is the base turned by exp_so3 of the spine share, to the last bit."""
    spine = np.arange(4)
    for scale in (0.0, 1e-12, 0.3):
        shares, q, dq = RNG.normal(size=(4, 3)), scale * RNG.normal(size=16), RNG.normal(size=16)
        rot, omega = np.linalg.qr(RNG.normal(size=(3, 3)))[0], RNG.normal(size=3)
        turned, rate = locomotion_parts._trunk_motion(rot, omega, shares, q, dq, spine)
        np.testing.assert_array_equal(turned, rot @ exp_so3(shares.T @ q[spine]))
        np.testing.assert_array_equal(rate, omega + shares.T @ dq[spine])
