"""Swing-foot trajectories: a Bezier arc from lift-off to a Raibert-style foothold.

The arc is the original's degree-4 Bezier with control points start, start, end,
end, end, the second and third raised by `lift_m`: the lift is front-loaded, so the
foot clears the ground early and lands nearly vertically.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from sim.control.jit import kernel
from spinestudy.config import ConfigModel, NonNegative


class SwingParams(ConfigModel):
    """The swing table of sim/config/locomotion.toml ([swing])."""

    lift_m: tuple[NonNegative, NonNegative]  # z raise of control points 1 and 2
    raibert_gain_s: NonNegative  # K in K (v - v_cmd)
    clip_m: tuple[NonNegative, NonNegative]  # |x|, |y| limit of the foothold offset
    touchdown_depth_m: NonNegative  # the arc ends this far below the lift-off height, so a lagging foot lands on time

    def foothold_plan(self, yaw: float, vx: float, wz: float, stance_s: float) -> FootholdPlan:
        """What the foothold planner's kernel aims for at a command, with this table's numbers."""
        clip_x, clip_y = self.clip_m
        return FootholdPlan(yaw, vx, wz, stance_s, self.raibert_gain_s, clip_x, clip_y, self.touchdown_depth_m)


class FootholdPlan(NamedTuple):
    """What a foothold is planned for (the commanded heading and speeds, the stance that follows) and the
    planner's numbers: K in K (v - v_cmd), the |x|, |y| clip of the offset, the touchdown depth."""

    yaw: float
    vx: float
    wz: float
    stance_s: float
    gain_s: float
    clip_x: float
    clip_y: float
    touchdown_depth_m: float


class BaseVelocity(NamedTuple):
    """The base's position and velocity (world) and its yaw rate, the foothold planner's view of the state."""

    pos: np.ndarray
    vel: np.ndarray
    wz: float


def bezier(start: np.ndarray, end: np.ndarray, s: float, params: SwingParams) -> tuple[np.ndarray, np.ndarray]:
    """Position and d/ds at progress s in [0, 1] of the swing from `start` to `end` (world, m).

    Control points P0 = P1 = start, P2 = P3 = P4 = end, with P1 and P2 raised by
    lift_m; the Bernstein weights are written out because this runs every step.
    """
    h1, h2 = params.lift_m
    return bezier_kernel(start, end, min(max(float(s), 0.0), 1.0), h1, h2)


@kernel
def bezier_kernel(start: np.ndarray, end: np.ndarray, s: float, h1: float, h2: float) -> tuple[np.ndarray, np.ndarray]:
    r = 1.0 - s
    b0, b1, b2, b3, b4 = r**4, 4.0 * s * r**3, 6.0 * s * s * r * r, 4.0 * s**3 * r, s**4
    position = (b0 + b1) * start + (b2 + b3 + b4) * end
    position[2] += b1 * h1 + b2 * h2
    # d/ds = 4 sum_i C(3, i) s^i r^(3-i) (P_{i+1} - P_i); only P2 - P1 moves horizontally
    velocity = (12.0 * s * r * r) * (end - start)
    velocity[2] += 4.0 * (r**3 * h1 + 3.0 * s * r * r * (h2 - h1) - 3.0 * s * s * r * h2)
    return position, velocity


@kernel
def raibert_offset(v: float, v_cmd: float, stance_s: float, gain_s: float, clip_m: float) -> float:
    """Raibert offset of the touchdown from the neutral foothold along one axis of the heading frame: half a
    stance ahead along the commanded velocity centres the stance under the hip; K (v - v_cmd) steps further
    out when the body is faster than commanded; clipped to +-clip_m."""
    return min(max(gain_s * (v - v_cmd) + 0.5 * stance_s * v_cmd, -clip_m), clip_m)


@kernel
def plan_footholds_kernel(
    footholds: np.ndarray,
    swinging: np.ndarray,
    remaining_s: np.ndarray,
    liftoff: np.ndarray,
    neutral: np.ndarray,
    base: BaseVelocity,
    plan: FootholdPlan,
) -> None:
    """Write the world touchdown points of the swinging legs into `footholds` (4, 3).

    Each is the hip's neutral foothold (`neutral`, base frame) where the hip will be at
    touchdown, `remaining_s` from now, on the commanded heading, plus the Raibert offset
    from the hip's velocity (base velocity plus the yaw rate about the base);
    its height is the lift-off height (`liftoff`, world) less the touchdown depth.
    """
    base_pos, base_vel, wz = base.pos, base.vel, base.wz
    yaw, cmd_vx, cmd_wz, stance_s = plan.yaw, plan.vx, plan.wz, plan.stance_s
    gain_s, clip_x, clip_y = plan.gain_s, plan.clip_x, plan.clip_y
    c, s = np.cos(yaw), np.sin(yaw)
    vx_w, vy_w = base_vel[0], base_vel[1]
    vx_heading, vy_heading = c * vx_w + s * vy_w, -s * vx_w + c * vy_w
    for leg in range(4):
        if not swinging[leg]:
            continue
        nx, ny = neutral[leg, 0], neutral[leg, 1]
        # the hip's velocity adds the yaw rate times d(R n)/d(yaw) = (-ny, nx), heading frame
        ox = raibert_offset(vx_heading - wz * ny, cmd_vx - cmd_wz * ny, stance_s, gain_s, clip_x)
        oy = raibert_offset(vy_heading + wz * nx, cmd_wz * nx, stance_s, gain_s, clip_y)
        t = remaining_s[leg]
        landing = yaw + cmd_wz * t
        cl, sl = np.cos(landing), np.sin(landing)
        lx, ly = nx + ox, ny + oy
        footholds[leg, 0] = base_pos[0] + vx_w * t + cl * lx - sl * ly
        footholds[leg, 1] = base_pos[1] + vy_w * t + sl * lx + cl * ly
        footholds[leg, 2] = max(liftoff[leg, 2], 0.0) - plan.touchdown_depth_m
