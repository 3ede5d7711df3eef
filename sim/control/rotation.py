"""SO(3) and the small linear algebra of the controller's kernels, shared by the kinematics, the MPC,
the controllers and the run log.

Each compiled kernel (`*_kernel`, `*_into`, the 3x3 products) sits beside the numpy function it is
equal to, so the one formula is written once. At 3-vectors and 3x3 matrices numpy spends more time
dispatching a call than computing it, and numba's @ goes through BLAS: the kernels spell the
arithmetic out. Euler angles everywhere in spinestudy are roll, pitch, yaw with
R = Rz(yaw) · Ry(pitch) · Rx(roll), the convention of the run log.
"""

from __future__ import annotations

import math

import numpy as np

from sim.control.jit import kernel

SMALL_ANGLE_RAD = 1e-9  # below it exp_so3 takes its limits sin(a)/a = 1, (1 - cos a)/a² = 1/2


def hat(w: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix with hat(w) @ v == cross(w, v)."""
    x, y, z = np.asarray(w, dtype=float).tolist()  # plain floats build the array faster than numpy scalars
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


@kernel
def hat_kernel(w: np.ndarray) -> np.ndarray:
    """hat inside a kernel."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


@kernel
def cross3_kernel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross of two 3-vectors, inside a kernel."""
    out = np.empty(3)
    cross3_into(a, b, out)
    return out


@kernel
def cross3_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """out = a x b without allocating (out may be a strided view, e.g. a Jacobian column)."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@kernel
def matmul3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b for 3x3 matrices."""
    out = np.empty((3, 3))
    matmul3_into(a, b, out)
    return out


@kernel
def matmul3_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """out = a @ b for 3x3 matrices, without allocating; out must not be a or b."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@kernel
def matvec3(a: np.ndarray, v: np.ndarray) -> np.ndarray:
    """a @ v for a 3x3 matrix and a 3-vector."""
    out = np.empty(3)
    for i in range(3):
        out[i] = a[i, 0] * v[0] + a[i, 1] * v[1] + a[i, 2] * v[2]
    return out


def solve3(J: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """np.linalg.solve for a 3x3 J by Cramer's rule (numpy's costs more at this size); None if J is singular."""
    x = np.empty(3)
    return x if solve3_into(J, b, x) else None


@kernel
def solve3_into(J: np.ndarray, b: np.ndarray, x: np.ndarray) -> bool:
    """solve3 into `x`, inside a kernel; False (x untouched) if J is singular."""
    a, b_, c, d, e, f, g, h, i = J[0, 0], J[0, 1], J[0, 2], J[1, 0], J[1, 1], J[1, 2], J[2, 0], J[2, 1], J[2, 2]
    r0, r1, r2 = b[0], b[1], b[2]
    m0, m1, m2 = e * i - f * h, d * i - f * g, d * h - e * g
    det = a * m0 - b_ * m1 + c * m2
    if abs(det) < 1e-12:
        return False
    x[0] = (r0 * m0 - b_ * (r1 * i - f * r2) + c * (r1 * h - e * r2)) / det
    x[1] = (a * (r1 * i - f * r2) - r0 * m1 + c * (d * r2 - r1 * g)) / det
    x[2] = (a * (e * r2 - r1 * h) - b_ * (d * r2 - r1 * g) + r0 * m2) / det
    return True


def vee(S: np.ndarray) -> np.ndarray:
    """Inverse of `hat` (takes the antisymmetric part, so it tolerates round-off)."""
    S = np.asarray(S, dtype=float)
    return 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])


def exp_so3(w: np.ndarray) -> np.ndarray:
    """Rotation by angle |w| about w/|w| (Rodrigues): I + sin(a)/a K + (1 - cos a)/a^2 K^2, K = hat(w)."""
    return exp_so3_kernel(np.asarray(w, dtype=float))


@kernel
def exp_so3_kernel(w: np.ndarray) -> np.ndarray:
    """exp_so3 of a float (3,) array, inside a kernel: the controller turns the trunk by it every step."""
    x, y, z = w[0], w[1], w[2]
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < SMALL_ANGLE_RAD:
        a, b = 1.0, 0.5
    else:
        a, b = math.sin(angle) / angle, (1.0 - math.cos(angle)) / angle**2
    turn = np.empty((3, 3))  # K^2 = w w^T - |w|^2 I
    turn[0, 0], turn[0, 1], turn[0, 2] = 1.0 + b * (-z * z - y * y), -a * z + b * (x * y), a * y + b * (x * z)
    turn[1, 0], turn[1, 1], turn[1, 2] = a * z + b * (x * y), 1.0 + b * (-z * z - x * x), -a * x + b * (y * z)
    turn[2, 0], turn[2, 1], turn[2, 2] = -a * y + b * (x * z), a * x + b * (y * z), 1.0 + b * (-y * y - x * x)
    return turn


NEAR_PI_RAD = 1e-6  # closer than this to pi, the antisymmetric part of R is too small to read the axis from


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector w with exp_so3(w) == R, |w| in [0, pi]."""
    R = np.asarray(R, dtype=float)
    angle = rotation_angle_kernel(R)
    if np.pi - angle < NEAR_PI_RAD:
        # near pi the antisymmetric part vanishes: read the axis from R + I = 2 a aᵀ
        B = 0.5 * (R + np.eye(3))
        axis = B[:, int(np.argmax(np.diag(B)))]
        axis = axis / np.linalg.norm(axis)
        near_pi: np.ndarray = angle * axis
        return near_pi
    return log_so3_kernel(R)


@kernel
def rotation_angle_kernel(R: np.ndarray) -> float:
    """The angle in [0, pi] of the rotation R, from its trace (clipped against round-off)."""
    return math.acos(min(max(0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0), -1.0), 1.0))


@kernel
def log_so3_kernel(R: np.ndarray) -> np.ndarray:
    """log_so3 inside a kernel, for a rotation away from pi (NEAR_PI_RAD): a / (2 sin a) times the
    antisymmetric part, whose limit 1/2 it takes below SMALL_ANGLE_RAD."""
    angle = rotation_angle_kernel(R)
    scale = 0.5 if angle < SMALL_ANGLE_RAD else 0.5 * angle / math.sin(angle)
    return np.array([scale * (R[2, 1] - R[1, 2]), scale * (R[0, 2] - R[2, 0]), scale * (R[1, 0] - R[0, 1])])


@kernel
def log_so3_rows_kernel(R: np.ndarray) -> np.ndarray:
    """log_so3_kernel of each of n rotations (n, 3, 3), as (n, 3)."""
    logs = np.empty((R.shape[0], 3))
    for i in range(R.shape[0]):
        logs[i] = log_so3_kernel(R[i])
    return logs


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) · Ry(pitch) · Rx(roll), also the URDF `rpy` convention."""
    R: np.ndarray = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
    return R


def matrix_to_rpy(R: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) with pitch in [-pi/2, pi/2]; inverse of `rpy_to_matrix`."""
    (r00, r01, _), (r10, r11, _), (r20, r21, r22) = np.asarray(R, dtype=float).tolist()  # plain floats: the
    # run loop logs this every control step, and numpy's scalar calls cost several times the arithmetic
    pitch = math.asin(min(max(-r20, -1.0), 1.0))
    if abs(r20) > 1.0 - 1e-12:
        # gimbal lock: only roll - yaw (or roll + yaw) is defined; put it all in yaw
        return np.array([0.0, pitch, math.atan2(-r01, r11)])
    return np.array([math.atan2(r21, r22), pitch, math.atan2(r10, r00)])


def transform(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Homogeneous 4x4 from a rotation and a translation."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T
