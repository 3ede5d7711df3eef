"""Representation-free MPC (Ding et al. 2021) for the stance forces of a single rigid body.

State x = (r, v, eta, omega): COM position and velocity (world), rotation error eta
with R = R_op · exp(hat(eta)) about the current attitude R_op (no Euler angles), and
body-frame angular velocity. The dynamics are linearised once per solve about the
current state and the previous forces, discretised over the horizon, and condensed
into a dense QP in the forces of the legs in stance only: a swing leg has no
variables at all, so the QP shrinks instead of carrying 0 <= f <= 0 rows.
Forces are what the ground exerts on each foot, world axes, N.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import daqp
import numpy as np

from sim.rotation import hat

GRAVITY = np.array([0.0, 0.0, -9.81])
_INF = 1e30  # daqp's "no bound"
_NX = 12  # r, v, eta, omega
_NU = 12  # 4 feet x (fx, fy, fz)


@dataclass(frozen=True)
class MpcParams:
    horizon: int = 6
    dt_s: float = 0.08
    decay: float = 0.95  # weight of step k is decay**k
    mu: float = 0.5  # friction pyramid |fx|, |fy| <= mu fz
    fz_max_factor: float = 3.0  # fz <= factor * m g / n_stance
    q_x: tuple[float, ...] = (1e5, 2e5, 3e5, 5e2, 1e3, 1e3, 1e4, 2e4, 8e2, 40.0, 40.0, 10.0)
    q_u: tuple[float, float, float] = (0.1, 0.2, 0.1)


@dataclass(frozen=True)
class RigidBody:
    """The single rigid body the MPC plans for: mass and inertia about the COM in body axes."""

    mass: float
    inertia: np.ndarray  # (3, 3)


@dataclass(frozen=True)
class MpcProblem:
    """One solve's inputs, world frame unless named."""

    rot: np.ndarray  # (3, 3) current attitude R_op, body -> world
    com: np.ndarray  # (3,)
    com_vel: np.ndarray  # (3,)
    omega_body: np.ndarray  # (3,)
    feet_rel: np.ndarray  # (4, 3) foot minus COM, held fixed over the horizon
    schedule: np.ndarray  # (horizon, 4) bool stance
    reference: np.ndarray  # (horizon, 12) desired x_1 .. x_H (eta part = log(R_op^T R_d))
    forces_op: np.ndarray  # (4, 3) the forces the linearisation is taken about (last solution)


def continuous_model(body: RigidBody, problem: MpcProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A_c, B_c, d_c of xdot = A_c x + B_c u + d_c, linearised about the problem's state."""
    I, Iinv = body.inertia, np.linalg.inv(body.inertia)
    Rt = problem.rot.T
    A = np.zeros((_NX, _NX))
    A[0:3, 3:6] = np.eye(3)
    A[6:9, 9:12] = np.eye(3)
    torque_op_body = Rt @ np.cross(problem.feet_rel, problem.forces_op).sum(axis=0)
    A[9:12, 6:9] = Iinv @ hat(torque_op_body)  # tilting the body turns the same world torque
    w = problem.omega_body
    A[9:12, 9:12] = Iinv @ (hat(I @ w) - hat(w) @ I)  # linearised gyroscopic term
    B = np.zeros((_NX, _NU))
    B[3:6] = np.tile(np.eye(3) / body.mass, 4)
    arms = np.stack([hat(p) for p in problem.feet_rel])  # (4, 3, 3)
    B[9:12] = np.concatenate(Iinv @ Rt @ arms, axis=1)
    d = np.zeros(_NX)
    d[3:6] = GRAVITY
    d[9:12] = Iinv @ np.cross(w, I @ w)
    return A, B, d


def discretise(A_c: np.ndarray, B_c: np.ndarray, d_c: np.ndarray, dt: float) -> tuple[np.ndarray, ...]:
    """Second-order hold: exact for the double integrators r, v and eta, omega."""
    Adt = A_c * dt
    A = np.eye(_NX) + Adt + 0.5 * Adt @ Adt
    G = dt * (np.eye(_NX) + 0.5 * Adt)
    return A, G @ B_c, G @ d_c


class StanceMpc:
    """Builds and solves the condensed QP; keeps the timings of the last call for the benchmark."""

    def __init__(self, params: MpcParams, body: RigidBody) -> None:
        self.params = params
        self.body = body
        H = params.horizon
        weights = params.decay ** np.arange(H)
        self._qx = (weights[:, None] * np.asarray(params.q_x)[None, :]).ravel()  # x_1..x_H
        self._qu = (weights[:, None] * np.tile(params.q_u, 4)[None, :]).ravel()  # u_0..u_{H-1}
        mu = params.mu
        self._friction = np.array([[1.0, 0.0, -mu], [1.0, 0.0, mu], [0.0, 1.0, -mu], [0.0, 1.0, mu]])
        self._friction_lo = np.array([-_INF, 0.0, -_INF, 0.0])
        self._friction_hi = np.array([0.0, _INF, 0.0, _INF])
        self.build_s = 0.0
        self.solve_s = 0.0
        self.last_exitflag = 1

    def condense(self, problem: MpcProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Hessian, gradient and the stance columns of U = (u_0, .., u_{H-1}) for the stance forces."""
        H, nx = self.params.horizon, _NX
        A, B, d = discretise(*continuous_model(self.body, problem), self.params.dt_s)
        powers = [np.eye(nx)]
        for _ in range(H):
            powers.append(A @ powers[-1])
        AB = [P @ B for P in powers[:H]]
        gamma = np.zeros((H * nx, H * _NU))
        free = np.zeros(H * nx)  # x_k with no force: A^k x0 + sum A^j d
        x = np.concatenate([problem.com, problem.com_vel, np.zeros(3), problem.omega_body])
        for k in range(H):
            x = A @ x + d
            free[k * nx:(k + 1) * nx] = x
            for j in range(k + 1):
                gamma[k * nx:(k + 1) * nx, j * _NU:(j + 1) * _NU] = AB[k - j]
        cols = np.flatnonzero(np.repeat(problem.schedule.reshape(-1), 3))
        gamma_s = gamma[:, cols]
        weighted = gamma_s * self._qx[:, None]
        hessian = gamma_s.T @ weighted + np.diag(self._qu[cols])
        u_ref = self._force_reference(problem.schedule)
        gradient = weighted.T @ (free - problem.reference.ravel()) - self._qu[cols] * u_ref[cols]
        return hessian, gradient, cols

    def _force_reference(self, schedule: np.ndarray) -> np.ndarray:
        """u_d: each stance foot carries an equal share of the weight."""
        n = np.maximum(schedule.sum(axis=1, keepdims=True), 1)
        fz = np.where(schedule, self.body.mass * -GRAVITY[2] / n, 0.0)
        u = np.zeros((self.params.horizon, 4, 3))
        u[:, :, 2] = fz
        return u.ravel()

    def constraints(self, schedule: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Bounds on every variable (0 <= fz <= fz_max) followed by the friction pyramid rows."""
        n_feet = int(schedule.sum())
        n_stance = np.repeat(schedule.sum(axis=1), schedule.sum(axis=1))  # per stance foot, in order
        fz_max = self.params.fz_max_factor * self.body.mass * -GRAVITY[2] / n_stance
        lo = np.tile([-_INF, -_INF, 0.0], n_feet)
        hi = np.tile([_INF, _INF, 0.0], n_feet)
        hi[2::3] = fz_max
        rows = np.kron(np.eye(n_feet), self._friction)
        return rows, np.concatenate([hi, np.tile(self._friction_hi, n_feet)]), np.concatenate(
            [lo, np.tile(self._friction_lo, n_feet)]
        )

    def solve(self, problem: MpcProblem) -> np.ndarray:
        """Step-0 forces (4, 3), zero for the legs not in stance now."""
        start = time.perf_counter()
        hessian, gradient, cols = self.condense(problem)
        rows, hi, lo = self.constraints(problem.schedule)
        built = time.perf_counter()
        solution, _, exitflag, _ = daqp.solve(hessian, gradient, rows, hi, lo)
        self.build_s, self.solve_s = built - start, time.perf_counter() - built
        self.last_exitflag = int(exitflag)
        forces = np.zeros(self.params.horizon * _NU)
        if exitflag >= 1:
            forces[cols] = solution
        else:  # infeasible or failed: fall back to the weight shared over the stance feet
            forces = self._force_reference(problem.schedule)
        return forces[:_NU].reshape(4, 3)
