"""Velocity commands and the MPC's reference trajectory, built in the world frame.

The user commands a body-frame forward speed and a yaw rate. Both ramp towards
their targets at a bounded rate (either sign). A commanded pose (x, y, yaw)
integrates them in the world frame, so when turning the forward command follows
the heading (the original used the body-x command as a world velocity). The
horizon extends that pose along the commanded arc.
"""

from __future__ import annotations

import numpy as np

from sim.rotation import log_so3, matrix_to_rpy, rot_z


def ramp(current: float, target: float, rate: float, dt: float) -> float:
    """Move `current` towards `target` by at most rate * dt."""
    step = rate * dt
    return current + float(np.clip(target - current, -step, step))


def arc(xy: np.ndarray, yaw: float, vx: float, wz: float, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 2) and headings (n,) after times t along a body-frame (vx, wz) arc."""
    headings = yaw + wz * t
    if abs(wz) < 1e-9:
        step = vx * t[:, None] * np.array([np.cos(yaw), np.sin(yaw)])
    else:
        radius = vx / wz
        step = radius * np.stack([np.sin(headings) - np.sin(yaw), np.cos(yaw) - np.cos(headings)], axis=1)
    return xy + step, headings


class CommandedPose:
    """The pose the commands would have put the base at; kept within a leash of the real one."""

    def __init__(self, xy: np.ndarray, yaw: float, leash_m: float, leash_rad: float) -> None:
        self.xy = np.asarray(xy, dtype=float).copy()
        self.yaw = float(yaw)
        self.leash_m = leash_m
        self.leash_rad = leash_rad

    def advance(self, vx: float, wz: float, dt: float, base_xy: np.ndarray, base_yaw: float) -> None:
        positions, headings = arc(self.xy, self.yaw, vx, wz, np.array([dt]))
        self.xy, self.yaw = positions[0], float(headings[0])
        # a pushed or slipping robot is not asked to make up more than the leash
        error = self.xy - base_xy
        distance = float(np.linalg.norm(error))
        if distance > self.leash_m:
            self.xy = base_xy + error * (self.leash_m / distance)
        yaw_error = (self.yaw - base_yaw + np.pi) % (2 * np.pi) - np.pi
        self.yaw = base_yaw + float(np.clip(yaw_error, -self.leash_rad, self.leash_rad))


def horizon_reference(
    pose: CommandedPose,
    vx: float,
    wz: float,
    height_m: float,
    com_base: np.ndarray,
    rot_now: np.ndarray,
    steps: int,
    dt: float,
) -> np.ndarray:
    """Desired MPC states (steps, 12) for x_1 .. x_H: COM, COM velocity, eta, body omega.

    The body is wanted level at `height_m`, on the commanded arc; eta is the rotation
    from the current attitude to the desired one, log(R_now^T R_d).
    """
    t = dt * np.arange(1, steps + 1)
    positions, headings = arc(pose.xy, pose.yaw, vx, wz, t)
    reference = np.zeros((steps, 12))
    omega = np.array([0.0, 0.0, wz])
    for k in range(steps):
        R_d = rot_z(headings[k])
        com_offset = R_d @ com_base
        reference[k, 0:2] = positions[k] + com_offset[:2]
        reference[k, 2] = height_m + com_offset[2]
        reference[k, 3:6] = R_d @ np.array([vx, 0.0, 0.0]) + np.cross(omega, com_offset)
        reference[k, 6:9] = log_so3(rot_now.T @ R_d)
        reference[k, 9:12] = omega
    return reference


def heading(rot: np.ndarray) -> float:
    """Yaw of a base attitude, rad."""
    return float(matrix_to_rpy(rot)[2])
