"""RF-MPC matrices and solutions against hand values, cross-checked with quadprog."""

import numpy as np
import pytest
import quadprog

from sim.control.mpc import AxisWeights, MpcParams, MpcProblem, StanceMpc, discretise, rigid_body
from sim.control.rotation import rot_x
from tests.sim.reference_impl import continuous_model

MASS = 4.0
BODY = rigid_body(MASS, np.diag([0.02, 0.04, 0.05]))
WEIGHT = MASS * 9.81
# feet symmetric about the COM, 0.2 m below it
FEET = np.array([[0.12, 0.1, -0.2], [0.12, -0.1, -0.2], [-0.12, 0.1, -0.2], [-0.12, -0.1, -0.2]])
PARAMS = MpcParams.model_validate(
    {
        "horizon": 6, "dt_s": 0.08, "decay": 0.95, "mu": 0.5, "fz_max_factor": 3.0, "fz_min_n": 0.0,
        "state_weights": {  # the original ESTER code's
            "position": {"x": 1e5, "y": 2e5, "z": 3e5}, "velocity": {"x": 5e2, "y": 1e3, "z": 1e3},
            "orientation": {"x": 1e4, "y": 2e4, "z": 8e2}, "angular_velocity": {"x": 40.0, "y": 40.0, "z": 10.0},
        },
        "force_weights": AxisWeights(x=0.1, y=0.2, z=0.1),
    }
)  # fmt: skip
LEVEL = np.eye(3)
ORIGIN = np.zeros(3)


def _problem(schedule: np.ndarray, rot: np.ndarray = LEVEL, com: np.ndarray = ORIGIN) -> MpcProblem:
    horizon = schedule.shape[0]
    reference = np.zeros((horizon, 12))  # hold the origin, level and still
    forces_op = np.zeros((4, 3))
    return MpcProblem(rot, com, np.zeros(3), np.zeros(3), FEET, schedule, reference, forces_op)


def test_discrete_model_is_the_hand_double_integrator() -> None:
    dt = 0.08
    problem = _problem(np.ones((6, 4), bool))
    A, B, d = discretise(*continuous_model(BODY, problem), dt)
    np.testing.assert_allclose(A[0:3, 3:6], dt * np.eye(3))
    np.testing.assert_allclose(A[6:9, 9:12], dt * np.eye(3))
    np.testing.assert_allclose(B[0:3, 0:3], 0.5 * dt**2 / MASS * np.eye(3))
    np.testing.assert_allclose(B[3:6, 9:12], dt / MASS * np.eye(3))
    np.testing.assert_allclose(d[3:6], [0.0, 0.0, -9.81 * dt])
    np.testing.assert_allclose(d[0:3], [0.0, 0.0, -0.5 * 9.81 * dt**2])
    # a vertical force at FL (arm (0.12, 0.1, -0.2)) has body torque (0.1 fz, -0.12 fz, 0): omega' = dt I^-1 tau
    np.testing.assert_allclose(B[9:12, 2], dt * np.array([0.1 / 0.02, -0.12 / 0.04, 0.0]))


def test_level_standing_body_carries_its_weight_evenly() -> None:
    mpc = StanceMpc(PARAMS, BODY)
    forces = mpc.solve(_problem(np.ones((6, 4), bool)))
    assert forces[:, 2].sum() == pytest.approx(WEIGHT, rel=1e-3)
    np.testing.assert_allclose(forces[:, 2], WEIGHT / 4, rtol=1e-3)
    np.testing.assert_allclose(forces[:, :2], 0.0, atol=1e-6)


def test_swing_legs_have_no_variables_and_no_force() -> None:
    schedule = np.ones((6, 4), bool)
    schedule[:, [1, 2]] = False  # a trot pair in swing
    mpc = StanceMpc(PARAMS, BODY)
    problem = _problem(schedule)
    hessian, _, cols = mpc.condense(problem)
    assert hessian.shape == (6 * 2 * 3, 6 * 2 * 3) and len(cols) == 36
    forces = mpc.solve(problem)
    np.testing.assert_array_equal(forces[[1, 2]], 0.0)
    assert forces[:, 2].sum() == pytest.approx(WEIGHT, rel=1e-2)


def test_lateral_offset_pushes_back_towards_the_reference() -> None:
    mpc = StanceMpc(PARAMS, BODY)
    forces = mpc.solve(_problem(np.ones((6, 4), bool), com=np.array([0.0, -0.01, 0.0])))
    assert forces[:, 1].sum() > 0.5  # push +y, back to y = 0
    assert np.all(np.abs(forces[:, 1]) <= 0.5 * forces[:, 2] + 1e-6)  # inside the friction pyramid


def test_roll_error_is_corrected_with_the_right_sign() -> None:
    mpc = StanceMpc(PARAMS, BODY)
    rot = rot_x(0.05)  # rolled left side up; reference level: eta_d = log(R^T I) = (-0.05, 0, 0)
    problem = _problem(np.ones((6, 4), bool), rot=rot)
    reference = problem.reference.copy()
    reference[:, 6] = -0.05
    problem = MpcProblem(**{**problem.__dict__, "reference": reference})
    forces = mpc.solve(problem)
    torque_body = rot.T @ np.cross(FEET, forces).sum(axis=0)
    assert torque_body[0] < -0.05  # roll back right
    left, right = forces[[0, 2], 2].sum(), forces[[1, 3], 2].sum()
    assert right > left


def test_daqp_matches_quadprog_on_a_constrained_trot_problem() -> None:
    schedule = np.zeros((6, 4), bool)
    schedule[:3, [0, 3]] = True
    schedule[3:, [1, 2]] = True
    mpc = StanceMpc(PARAMS, BODY)
    problem = MpcProblem(
        np.eye(3),
        np.array([0.0, 0.0, -0.01]),
        np.array([-0.2, 0.0, 0.0]),
        np.array([0.0, 0.0, 0.3]),
        FEET,
        schedule,
        np.tile([0.05, 0, 0, 0.6, 0, 0, 0, 0, 0, 0, 0, 0], (6, 1)).astype(float),
        np.zeros((4, 3)),
    )
    hessian, gradient, cols = mpc.condense(problem)
    rows, hi, lo = mpc.constraints(schedule)
    n = len(cols)
    # quadprog: min 1/2 x'Gx - a'x s.t. C'x >= b
    bound_rows = np.eye(n)[2::3]
    C = np.vstack([bound_rows, -bound_rows, rows[hi[n:] < 1e29] * -1, rows[lo[n:] > -1e29]])
    b = np.concatenate([np.zeros(n // 3), -hi[2:n:3], -hi[n:][hi[n:] < 1e29], lo[n:][lo[n:] > -1e29]])
    reference_x = quadprog.solve_qp(hessian, -gradient, C.T, b)[0]
    forces = mpc.solve(problem)
    full = np.zeros(72)
    full[cols] = reference_x
    np.testing.assert_allclose(forces, full[:12].reshape(4, 3), atol=1e-4 * WEIGHT)
    assert forces[[0, 3], 0].sum() > 0  # accelerate forward towards 0.6 m/s
