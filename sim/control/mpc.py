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

from dataclasses import dataclass
from typing import Annotated, NamedTuple

import daqp
import numpy as np
from pydantic import Field

from sim.control.jit import kernel
from sim.control.rotation import cross3_kernel, hat_kernel, matmul3, matvec3
from spinestudy.config import ConfigModel, Float, Int, NonNegative, Positive
from spinestudy.constants import GRAVITY_MPS2

GRAVITY = np.array([0.0, 0.0, -GRAVITY_MPS2])
_INF = 1e30  # daqp's "no bound"
_NX = 12  # r, v, eta, omega
_NU = 12  # 4 feet x (fx, fy, fz)
_A_KINEMATIC = np.zeros((_NX, _NX))  # r' = v, eta' = omega
_A_KINEMATIC[0:3, 3:6] = _A_KINEMATIC[6:9, 9:12] = np.eye(3)
_EYE = np.eye(_NX)


class AxisWeights(ConfigModel):
    """One weight per axis of a 3-vector."""

    x: NonNegative
    y: NonNegative
    z: NonNegative

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.z)


class StateWeights(ConfigModel):
    """The diagonal of Q, named: the weight of each state error per axis, in the state's order
    r (COM position, world), v (COM velocity, world), eta (rotation error, body), omega (angular velocity, body)."""

    position: AxisWeights
    velocity: AxisWeights
    orientation: AxisWeights
    angular_velocity: AxisWeights

    def q_x(self) -> tuple[float, ...]:
        """The 12 weights in state order."""
        parts = (self.position, self.velocity, self.orientation, self.angular_velocity)
        return tuple(w for part in parts for w in part.as_tuple())


class MpcParams(ConfigModel):
    """The MPC's table of sim/config/locomotion.toml ([mpc])."""

    horizon: Annotated[Int, Field(ge=1)]  # steps
    dt_s: Positive
    decay: Annotated[Float, Field(gt=0.0, le=1.0)]  # weight of step k is decay**k
    mu: Positive  # friction pyramid |fx|, |fy| <= mu fz
    fz_max_factor: Positive  # fz <= factor * m g / n_stance
    fz_min_n: NonNegative  # fz >= this for every stance foot: an unloaded stance foot slides
    state_weights: StateWeights  # Q
    force_weights: AxisWeights  # R, per foot: fx, fy, fz


class RigidBody(NamedTuple):
    """The single rigid body the MPC plans for: mass and inertia about the COM in body axes (`rigid_body`)."""

    mass: float
    inertia: np.ndarray  # (3, 3)
    inertia_inv: np.ndarray  # its inverse, once


def rigid_body(mass: float, inertia: np.ndarray) -> RigidBody:
    return RigidBody(float(mass), inertia, np.linalg.inv(inertia))


class Linearisation(NamedTuple):
    """The state and forces one solve's dynamics are linearised about, world frame unless named."""

    rot: np.ndarray  # (3, 3) current attitude R_op, body -> world
    com: np.ndarray  # (3,)
    com_vel: np.ndarray  # (3,)
    omega_body: np.ndarray  # (3,)
    feet_rel: np.ndarray  # (4, 3) foot minus COM, held fixed over the horizon
    forces_op: np.ndarray  # (4, 3) the last solution


class QpLayout(NamedTuple):
    """What the condensed QP's shape and weights are for one contact schedule (see Pattern)."""

    dt: float  # the horizon's step, s
    gather: np.ndarray  # (12 H, n) flat index into the stacked A^n B (n = H: zero) of each condensed entry
    qx: np.ndarray  # (12 H,) state weights over x_1..x_H
    qu: np.ndarray  # (n,) force weights
    qu_uref: np.ndarray  # (n,) force weights times the reference forces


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

    def linearisation(self) -> Linearisation:
        return Linearisation(self.rot, self.com, self.com_vel, self.omega_body, self.feet_rel, self.forces_op)


@kernel
def com_motion(
    rot: np.ndarray, base_pos: np.ndarray, base_vel: np.ndarray, base_omega: np.ndarray, com_base: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """COM position and velocity (world) and body-frame angular velocity of a rigid body whose frame
    is at `base_pos` with attitude `rot` (body -> world), its COM at `com_base` in that frame."""
    arm = matvec3(rot, com_base)
    omega_body = np.empty(3)
    for i in range(3):
        omega_body[i] = rot[0, i] * base_omega[0] + rot[1, i] * base_omega[1] + rot[2, i] * base_omega[2]
    return base_pos + arm, base_vel + cross3_kernel(base_omega, arm), omega_body


@kernel
def continuous_model_kernel(
    body: RigidBody, rot: np.ndarray, feet_rel: np.ndarray, forces_op: np.ndarray, w: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A_c, B_c, d_c of xdot = A_c x + B_c u + d_c, linearised about attitude `rot`, body rate `w` and the forces
    `forces_op` on the feet at `feet_rel` from the COM."""
    I, Iinv, mass = body.inertia, body.inertia_inv, body.mass  # noqa: E741 - I: the inertia tensor
    Rt = np.ascontiguousarray(rot.T)
    # world torque about the COM per foot force: arms = (hat(p_1) .. hat(p_4))
    arms = np.zeros((3, _NU))
    torque_op = np.zeros(3)  # and the world torque of the forces the linearisation is taken about
    for leg in range(4):
        x, y, z = feet_rel[leg, 0], feet_rel[leg, 1], feet_rel[leg, 2]
        c = 3 * leg
        arms[0, c + 1], arms[0, c + 2] = -z, y
        arms[1, c], arms[1, c + 2] = z, -x
        arms[2, c], arms[2, c + 1] = -y, x
        torque_op += cross3_kernel(feet_rel[leg], forces_op[leg])
    A = _A_KINEMATIC.copy()
    A[9:12, 6:9] = matmul3(Iinv, hat_kernel(matvec3(Rt, torque_op)))  # tilting the body turns the same world torque
    Iw = matvec3(I, w)
    A[9:12, 9:12] = matmul3(Iinv, hat_kernel(Iw) - matmul3(hat_kernel(w), I))  # linearised gyroscopic term
    B = np.zeros((_NX, _NU))
    for leg in range(4):
        for axis in range(3):
            B[3 + axis, 3 * leg + axis] = 1.0 / mass
    IinvRt = matmul3(Iinv, Rt)
    for i in range(3):
        for j in range(_NU):
            B[9 + i, j] = IinvRt[i, 0] * arms[0, j] + IinvRt[i, 1] * arms[1, j] + IinvRt[i, 2] * arms[2, j]
    d = np.zeros(_NX)
    d[3:6] = GRAVITY
    d[9:12] = matvec3(Iinv, cross3_kernel(w, Iw))
    return A, B, d


@kernel
def discretise(
    A_c: np.ndarray, B_c: np.ndarray, d_c: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Second-order hold: exact for the double integrators r, v and eta, omega."""
    Adt = A_c * dt
    G = _EYE + 0.5 * Adt
    A = _EYE + Adt @ G
    G *= dt
    return A, G @ B_c, G @ d_c


@kernel
def condensed_qp_kernel(
    body: RigidBody, point: Linearisation, reference: np.ndarray, layout: QpLayout
) -> tuple[np.ndarray, np.ndarray]:
    """Hessian and gradient of the QP in the stance forces (see StanceMpc.condense)."""
    omega_body = point.omega_body
    model = continuous_model_kernel(body, point.rot, point.feet_rel, point.forces_op, omega_body)
    A, B, d = discretise(model[0], model[1], model[2], layout.dt)
    gather, qx, qu, qu_uref = layout.gather, layout.qx, layout.qu, layout.qu_uref
    x0 = np.zeros(_NX)
    x0[0:3], x0[3:6], x0[9:12] = point.com, point.com_vel, omega_body
    H = reference.shape[0]
    AB = np.zeros((H + 1, _NX, _NU))  # AB[n] = A^n B; AB[H] = 0 fills the blocks above the diagonal
    AB[0] = B
    error = np.empty(H * _NX)  # x_k with no force (A^k x0 + sum A^j d) minus the reference
    x = A @ x0 + d
    error[:_NX] = x - reference[0]
    for n in range(1, H):
        AB[n] = A @ AB[n - 1]
        x = A @ x + d
        error[n * _NX : (n + 1) * _NX] = x - reference[n]
    flat = AB.ravel()
    rows, n_vars = gather.shape
    gamma_s = np.empty((rows, n_vars))  # (H nx, n): the prediction matrix's stance columns only
    weighted = np.empty((rows, n_vars))
    for r in range(rows):
        for c in range(n_vars):
            g = flat[gather[r, c]]
            gamma_s[r, c] = g
            weighted[r, c] = g * qx[r]
    hessian = gamma_s.T @ weighted
    for c in range(n_vars):
        hessian[c, c] += qu[c]
    gradient = weighted.T @ error - qu_uref
    return hessian, gradient


@dataclass(frozen=True)
class Pattern:
    """Index arrays, weights and constraints for one contact schedule."""

    cols: np.ndarray  # stance variables among U's 12 H entries
    now: np.ndarray  # the first of them, u_0's: the forces applied now
    layout: QpLayout  # the condensing's index arrays and weights
    rows: np.ndarray  # friction pyramid rows
    upper: np.ndarray  # bounds, then row upper limits
    lower: np.ndarray


class StanceMpc:
    """Builds and solves the condensed QP."""

    def __init__(self, params: MpcParams, body: RigidBody) -> None:
        self.params = params
        self.body = body
        H = params.horizon
        weights = params.decay ** np.arange(H)
        self.qx = (weights[:, None] * np.asarray(params.state_weights.q_x())[None, :]).ravel()  # Q over x_1..x_H
        self._qu = (weights[:, None] * np.tile(params.force_weights.as_tuple(), 4)[None, :]).ravel()  # u_0..u_{H-1}
        mu = params.mu
        self._friction = np.array([[1.0, 0.0, -mu], [1.0, 0.0, mu], [0.0, 1.0, -mu], [0.0, 1.0, mu]])
        self._friction_lo = np.array([-_INF, 0.0, -_INF, 0.0])
        self._friction_hi = np.array([0.0, _INF, 0.0, _INF])
        self._patterns: dict[bytes, Pattern] = {}

    def condense(self, problem: MpcProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Hessian, gradient and the stance columns of U = (u_0, .., u_{H-1}) for the stance forces."""
        return self._condense(problem, self.pattern(problem.schedule))

    def _condense(self, problem: MpcProblem, pattern: Pattern) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        hessian, gradient = condensed_qp_kernel(self.body, problem.linearisation(), problem.reference, pattern.layout)
        return hessian, gradient, pattern.cols

    def _force_reference(self, schedule: np.ndarray) -> np.ndarray:
        """u_d: each stance foot carries an equal share of the weight."""
        n = np.maximum(schedule.sum(axis=1, keepdims=True), 1)
        fz = np.where(schedule, self.body.mass * -GRAVITY[2] / n, 0.0)
        u = np.zeros((self.params.horizon, 4, 3))
        u[:, :, 2] = fz
        return u.ravel()

    def pattern(self, schedule: np.ndarray) -> Pattern:
        """What depends on the contact pattern only; a gait repeats a few, so each is built once."""
        key = schedule.tobytes()
        if key not in self._patterns:
            self._patterns[key] = self._build_pattern(schedule)
        return self._patterns[key]

    def constraints(self, schedule: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Bounds on every variable (fz_min <= fz <= fz_max) followed by the friction pyramid rows."""
        pattern = self.pattern(schedule)
        return pattern.rows, pattern.upper, pattern.lower

    def _build_pattern(self, schedule: np.ndarray) -> Pattern:
        H = self.params.horizon
        cols = np.flatnonzero(np.repeat(schedule.reshape(-1), 3))
        step = cols // _NU  # the step each variable acts at
        k = np.repeat(np.arange(H), _NX)[:, None]  # the state x_{k+1} each row predicts
        power = np.where(step[None, :] <= k, k - step[None, :], H)  # row block k, column step j: A^(k-j) B
        row = np.tile(np.arange(_NX), H)[:, None]
        col = (cols % _NU)[None, :]
        qu = self._qu[cols]
        n_feet = int(schedule.sum())
        n_stance = np.repeat(schedule.sum(axis=1), schedule.sum(axis=1))  # per stance foot, in order
        fz_max = self.params.fz_max_factor * self.body.mass * -GRAVITY[2] / n_stance
        lower = np.tile([-_INF, -_INF, self.params.fz_min_n], n_feet)
        upper = np.tile([_INF, _INF, 0.0], n_feet)
        upper[2::3] = fz_max
        return Pattern(
            cols=cols,
            now=cols[cols < _NU],
            layout=QpLayout(
                dt=float(self.params.dt_s),
                gather=(power * _NX + row) * _NU + col,
                qx=self.qx,
                qu=qu,
                qu_uref=qu * self._force_reference(schedule)[cols],
            ),
            rows=np.kron(np.eye(n_feet), self._friction),
            upper=np.concatenate([upper, np.tile(self._friction_hi, n_feet)]),
            lower=np.concatenate([lower, np.tile(self._friction_lo, n_feet)]),
        )

    def solve(self, problem: MpcProblem) -> np.ndarray:
        """Step-0 forces (4, 3), zero for the legs not in stance now."""
        pattern = self.pattern(problem.schedule)
        hessian, gradient, _ = self._condense(problem, pattern)
        return self.solve_condensed(hessian, gradient, problem.schedule, pattern)

    def solve_condensed(
        self, hessian: np.ndarray, gradient: np.ndarray, schedule: np.ndarray, pattern: Pattern
    ) -> np.ndarray:
        """`solve` from the condensed QP of `schedule` (its `pattern`): the locomotion controller builds it
        from the state in one kernel call."""
        solution, _, exitflag, _ = daqp.solve(hessian, gradient, pattern.rows, pattern.upper, pattern.lower)
        if exitflag < 1:  # infeasible or failed: fall back to the weight shared over the stance feet
            return self._force_reference(schedule)[:_NU].reshape(4, 3)
        forces = np.zeros(_NU)  # u_0 only: the columns come in step order, so its variables are the first
        forces[pattern.now] = solution[: len(pattern.now)]
        return forces.reshape(4, 3)
