"""Velocity commands and the MPC's reference trajectory, built in the world frame.

The user commands a body-frame forward speed and a yaw rate. Both ramp towards
their targets at a bounded rate (either sign). A commanded pose (x, y, yaw)
integrates them in the world frame, so when turning the forward command follows
the heading (the original used the body-x command as a world velocity). The
horizon extends that pose along the commanded arc.
"""

from __future__ import annotations

import math

import numpy as np

_VEE = (np.array([2, 0, 1]), np.array([1, 2, 0]))  # (row, column) of the skew part's x, y, z


def ramp(current: float, target: float, rate: float, dt: float) -> float:
    """Move `current` towards `target` by at most rate * dt."""
    step = rate * dt
    return current + min(max(target - current, -step), step)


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
        mid = self.yaw + 0.5 * wz * dt  # the chord of a short arc points along the mid heading
        x = self.xy[0] + vx * dt * math.cos(mid)
        y = self.xy[1] + vx * dt * math.sin(mid)
        self.yaw += wz * dt
        # a pushed or slipping robot is not asked to make up more than the leash
        ex, ey = x - base_xy[0], y - base_xy[1]
        distance = math.hypot(ex, ey)
        if distance > self.leash_m:
            x, y = base_xy[0] + ex * self.leash_m / distance, base_xy[1] + ey * self.leash_m / distance
        self.xy = np.array([x, y])
        yaw_error = (self.yaw - base_yaw + math.pi) % (2 * math.pi) - math.pi
        self.yaw = base_yaw + min(max(yaw_error, -self.leash_rad), self.leash_rad)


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
    c, s = np.cos(headings), np.sin(headings)
    offset_x = c * com_base[0] - s * com_base[1]  # R_d com_base, R_d = Rz(heading)
    offset_y = s * com_base[0] + c * com_base[1]
    reference = np.zeros((steps, 12))
    reference[:, 0] = positions[:, 0] + offset_x
    reference[:, 1] = positions[:, 1] + offset_y
    reference[:, 2] = height_m + com_base[2]
    reference[:, 3] = c * vx - wz * offset_y  # R_d (vx, 0, 0) + (0, 0, wz) x offset
    reference[:, 4] = s * vx + wz * offset_x
    desired = np.zeros((steps, 3, 3))
    desired[:, 0, 0], desired[:, 0, 1], desired[:, 1, 0], desired[:, 1, 1] = c, -s, s, c
    desired[:, 2, 2] = 1.0
    reference[:, 6:9] = _log_many(rot_now.T @ desired)
    reference[:, 11] = wz
    return reference


def _log_many(R: np.ndarray) -> np.ndarray:
    """log_so3 of a stack (n, 3, 3) of rotations well away from pi (the leash keeps them so)."""
    cos_angle = np.clip(0.5 * (R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0), -1.0, 1.0)
    angle = np.arccos(cos_angle)
    small = angle < 1e-6
    scale = np.where(small, 0.5, 0.5 * angle / np.sin(np.where(small, 1.0, angle)))
    skew = R - R.transpose(0, 2, 1)
    return scale[:, None] * skew[:, _VEE[0], _VEE[1]]


def heading(rot: np.ndarray) -> float:
    """Yaw of a base attitude (R = Rz(yaw) Ry(pitch) Rx(roll)), rad."""
    return math.atan2(rot[1, 0], rot[0, 0])
