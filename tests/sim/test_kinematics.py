"""Leg FK matches the model, IK round-trips, Jacobians and the stance-torque sign by hand."""

import numpy as np
import pytest

from sim.control.kinematics import Kinematics, composite_body, stance_torques
from sim.control.model import ACTUATED, Leg, load_robot
from sim.control.rotation import cross3_kernel, rpy_to_matrix, transform

MODEL = load_robot()
KIN = Kinematics(MODEL)
BASE = transform(rpy_to_matrix(0.05, -0.1, 0.3), np.array([0.2, -0.1, 0.22]))


def _bent(seed: int) -> np.ndarray:
    q = MODEL.standing_pose()
    q += np.random.default_rng(seed).uniform(-0.2, 0.2, size=q.shape)
    return q


def test_feet_match_the_model_and_the_original_urdf() -> None:
    q = _bent(1)
    feet, _hips, _ = KIN.evaluate(BASE, q)
    np.testing.assert_allclose(feet, MODEL.foot_positions(BASE, q), atol=1e-12)
    # standing, base at the origin: F (0.09907, +-0.10945, -0.24106), R (-0.16522, +-0.10845, -0.24284)
    feet0, hips0, _ = KIN.evaluate(np.eye(4), MODEL.standing_pose())
    np.testing.assert_allclose(feet0[0], [0.09907, 0.10945, -0.24106], atol=2e-4)
    np.testing.assert_allclose(feet0[3], [-0.16522, -0.10845, -0.24284], atol=2e-4)
    # front roll joints at (0.11438, +-0.0638, -0.04097); the front hip frame is pitched -45 deg
    np.testing.assert_allclose(hips0[0][:3, 3], [0.11438, 0.0638, -0.04097], atol=1e-4)
    np.testing.assert_allclose(hips0[0][:3, 0], [np.sqrt(0.5), 0.0, np.sqrt(0.5)], atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_ik_round_trips_through_fk(seed: int) -> None:
    q = _bent(seed)
    feet, hips, _ = KIN.evaluate(BASE, q)
    for leg in Leg:
        foot_hip = np.linalg.solve(hips[leg], np.append(feet[leg], 1.0))[:3]
        angles, reachable = KIN.inverse(leg, foot_hip)
        assert reachable
        np.testing.assert_allclose(angles, q[KIN.leg_columns(leg)], atol=1e-9)


def test_unreachable_target_is_flagged() -> None:
    _, reachable = KIN.inverse(Leg.FL, np.array([0.0, 0.05, -0.5]))
    assert not reachable


def test_jacobian_matches_a_finite_difference() -> None:
    q, h = _bent(3), 1e-6
    _, _, jac = KIN.evaluate(BASE, q)
    for j in range(len(ACTUATED)):
        dq = np.zeros(len(ACTUATED))
        dq[j] = h
        diff = (KIN.evaluate(BASE, q + dq)[0] - KIN.evaluate(BASE, q - dq)[0]) / (2 * h)
        np.testing.assert_allclose(jac[:, :, j], diff, atol=1e-7)


def test_rotation_axes_match_a_finite_difference() -> None:
    """The foot's angular velocity per joint rate: d R_foot / dq_j R_footᵀ is the skew matrix of axis j."""
    q, h = _bent(4), 1e-6
    for leg in Leg:
        axes = KIN.rotation_axes(BASE, q, leg)
        foot = MODEL.feet[leg.key]
        for j in range(len(ACTUATED)):
            dq = np.zeros(len(ACTUATED))
            dq[j] = h
            plus, minus = (MODEL.link_poses(BASE, q + s * dq)[foot][:3, :3] for s in (1.0, -1.0))
            W = (plus - minus) / (2 * h) @ MODEL.link_poses(BASE, q)[foot][:3, :3].T
            np.testing.assert_allclose(axes[:, j], [W[2, 1], W[0, 2], W[1, 0]], atol=1e-7)


def test_mass_jacobian_is_the_chain_momentum() -> None:
    """Σ m Jv over the leg's links: the leg's mass times its COM's Jacobian, by finite difference."""
    q, h = _bent(5), 1e-6
    joints = ("fl_roll", "fl_pitch", "fl_knee")
    links = [name for name in MODEL.links if name.startswith("fl_") and name != "fl_hip_mount"]

    def momentum_point(angles: np.ndarray) -> np.ndarray:
        poses = MODEL.link_poses(np.eye(4), angles)
        return sum(MODEL.links[n].mass * (poses[n][:3, :3] @ MODEL.links[n].com + poses[n][:3, 3]) for n in links)

    G = MODEL.mass_jacobian(q, joints)
    for k, name in enumerate(joints):
        dq = np.zeros(len(ACTUATED))
        dq[ACTUATED.index(name)] = h
        np.testing.assert_allclose(G[:, k], (momentum_point(q + dq) - momentum_point(q - dq)) / (2 * h), atol=1e-8)


def test_stance_torque_sign_by_hand() -> None:
    # one joint about y at the origin, foot 0.2 m below: J = y x (0, 0, -0.2) = (-0.2, 0, 0) per rad.
    # The ground pushing the foot backwards (-x) by 10 N needs the leg to push forward on the ground,
    # tau = -J^T f = -(-0.2)(-10) = -2 Nm about y (which swings the foot forward, against the ground).
    jac = np.zeros((4, 3, 16))
    jac[0, :, 5] = [-0.2, 0.0, 0.0]
    forces = np.zeros((4, 3))
    forces[0] = [-10.0, 0.0, 30.0]
    tau = stance_torques(jac, forces)
    assert tau[5] == pytest.approx(-2.0)
    assert np.count_nonzero(tau) == 1


def test_composite_body_of_the_standing_robot() -> None:
    mass, com, inertia = composite_body(MODEL, np.zeros(16))
    assert mass == pytest.approx(MODEL.total_mass)
    # the original URDF (no feet, no head, zero pose): COM (-0.0557, -0.0045, -0.0532), Ixx 0.0744, Iyy 0.1336
    np.testing.assert_allclose(com, [-0.0557, -0.0045, -0.0532], atol=3e-3)
    np.testing.assert_allclose(np.diag(inertia), [0.0744, 0.1336, 0.1239], rtol=0.08)


def test_solve3_matches_numpy_and_flags_singular_legs() -> None:
    from sim.control.rotation import solve3

    J = np.array([[0.1, -0.02, 0.03], [0.0, 0.12, -0.01], [0.05, 0.0, 0.2]])
    b = np.array([0.3, -0.1, 0.2])
    np.testing.assert_allclose(solve3(J, b), np.linalg.solve(J, b), rtol=1e-12)
    J[:, 2] = J[:, 0] + J[:, 1]  # a straight leg: dependent columns
    assert solve3(J, b) is None


def test_spine_shares_split_the_trunk_inertia() -> None:
    from sim.control.kinematics import spine_inertia_shares

    shares = spine_inertia_shares(MODEL, MODEL.standing_pose())
    pitch, yaw = shares[[0, 2], 1], shares[[1, 3], 2]
    np.testing.assert_allclose(shares[[0, 2]][:, [0, 2]], 0.0, atol=1e-12)  # pitch joints turn about y only
    # the front and rear ends plus the centre link make up the robot, so the two shares sum below 1,
    # the heavy rear end (rear_spine_yaw 1.38 kg) taking the larger part
    assert 0.85 < pitch.sum() < 1.0 and 0.85 < yaw.sum() < 1.0
    assert pitch[1] > 2 * pitch[0]


def test_cross_helpers_match_numpy() -> None:
    a, b = np.array([0.3, -1.2, 2.0]), np.array([-0.7, 0.4, 1.5])
    # hand: (ay bz - az by, az bx - ax bz, ax by - ay bx)
    expected = np.array([-1.2 * 1.5 - 2.0 * 0.4, 2.0 * -0.7 - 0.3 * 1.5, 0.3 * 0.4 - -1.2 * -0.7])
    np.testing.assert_allclose(cross3_kernel(a, b), expected)
