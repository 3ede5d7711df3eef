"""Velocity commands and the MPC's reference trajectory, built in the world frame.

The user commands a body-frame forward speed and a yaw rate. Both ramp towards
their targets at a bounded rate (either sign). A commanded pose (x, y, yaw)
integrates them in the world frame, so when turning the forward command follows
the heading (the original used the body-x command as a world velocity). The
horizon extends that pose along the commanded arc.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from sim.control.jit import kernel
from sim.control.rotation import log_so3_kernel


def ramp(current: float, target: float, rate: float, dt: float) -> float:
    """Move `current` towards `target` by at most rate * dt."""
    step = rate * dt
    return current + min(max(target - current, -step), step)


@kernel
def arc(xy: np.ndarray, yaw: float, vx: float, wz: float, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 2) and headings (n,) after times t along a body-frame (vx, wz) arc."""
    headings = yaw + wz * t
    positions = np.empty((len(t), 2))
    if abs(wz) < 1e-9:
        positions[:, 0] = xy[0] + vx * t * np.cos(yaw)
        positions[:, 1] = xy[1] + vx * t * np.sin(yaw)
    else:
        radius = vx / wz
        positions[:, 0] = xy[0] + radius * (np.sin(headings) - np.sin(yaw))
        positions[:, 1] = xy[1] + radius * (np.cos(yaw) - np.cos(headings))
    return positions, headings


class CommandedPose:
    """The pose the commands would have put the base at; kept within a leash of the real one."""

    def __init__(self, xy: np.ndarray, yaw: float, leash_m: float, leash_rad: float) -> None:
        self.xy = np.asarray(xy, dtype=float).copy()
        self.yaw = float(yaw)
        self.leash_m = leash_m
        self.leash_rad = leash_rad

    def advance(self, vx: float, wz: float, dt: float, base_xy: np.ndarray, base_yaw: float) -> None:
        # in plain floats: numpy's scalars round the same and cost several times more per operation
        (x0, y0), (bx, by) = self.xy.tolist(), base_xy.tolist()
        mid = self.yaw + 0.5 * wz * dt  # the chord of a short arc points along the mid heading
        x = x0 + vx * dt * math.cos(mid)
        y = y0 + vx * dt * math.sin(mid)
        self.yaw += wz * dt
        # a pushed or slipping robot is not asked to make up more than the leash
        ex, ey = x - bx, y - by
        distance = math.hypot(ex, ey)
        if distance > self.leash_m:
            x, y = bx + ex * self.leash_m / distance, by + ey * self.leash_m / distance
        self.xy = np.array([x, y])
        yaw_error = (self.yaw - base_yaw + math.pi) % (2 * math.pi) - math.pi
        self.yaw = base_yaw + min(max(yaw_error, -self.leash_rad), self.leash_rad)


class PoseCommand(NamedTuple):
    """The commanded pose (world xy, yaw) and the commands (body vx, yaw rate wz) the horizon extends it by."""

    xy: np.ndarray
    yaw: float
    vx: float
    wz: float


@kernel
def horizon_reference_kernel(
    command: PoseCommand, height_m: float, com_base: np.ndarray, rot_now: np.ndarray, steps: int, dt: float
) -> np.ndarray:
    """Desired MPC states (steps, 12) for x_1 .. x_H: COM, COM velocity, eta, body omega.

    The body is wanted level at `height_m`, on the commanded arc; eta is the rotation
    from the current attitude to the desired one, log(R_now^T R_d).
    """
    xy, yaw, vx, wz = command.xy, command.yaw, command.vx, command.wz
    t = dt * np.arange(1, steps + 1)
    positions, headings = arc(xy, yaw, vx, wz, t)
    reference = np.zeros((steps, 12))
    for k in range(steps):
        c, s = np.cos(headings[k]), np.sin(headings[k])
        offset_x = c * com_base[0] - s * com_base[1]  # R_d com_base, R_d = Rz(heading)
        offset_y = s * com_base[0] + c * com_base[1]
        reference[k, 0] = positions[k, 0] + offset_x
        reference[k, 1] = positions[k, 1] + offset_y
        reference[k, 2] = height_m + com_base[2]
        reference[k, 3] = c * vx - wz * offset_y  # R_d (vx, 0, 0) + (0, 0, wz) x offset
        reference[k, 4] = s * vx + wz * offset_x
        # R_now^T R_d, whose log is eta; the leash keeps its angle well away from pi
        error = np.empty((3, 3))
        for i in range(3):
            error[i, 0] = rot_now[0, i] * c + rot_now[1, i] * s
            error[i, 1] = -rot_now[0, i] * s + rot_now[1, i] * c
            error[i, 2] = rot_now[2, i]
        reference[k, 6:9] = log_so3_kernel(error)
        reference[k, 11] = wz
    return reference


def heading(rot: np.ndarray) -> float:
    """Yaw of a base attitude (R = Rz(yaw) Ry(pitch) Rx(roll)), rad."""
    return math.atan2(rot[1, 0], rot[0, 0])
