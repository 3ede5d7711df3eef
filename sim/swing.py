"""Swing-foot trajectories: a Bezier arc from lift-off to a Raibert-style foothold.

The arc is the original's degree-4 Bezier with control points start, start, end,
end, end, the second and third raised by `lift_m`: the lift is front-loaded, so the
foot clears the ground early and lands nearly vertically.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

@dataclass(frozen=True)
class SwingParams:
    lift_m: tuple[float, float] = (0.03, 0.05)  # z raise of control points 1 and 2
    raibert_gain_s: float = 0.101  # K in K (v - v_cmd)
    clip_m: tuple[float, float] = (0.055, 0.015)  # |x|, |y| limit of the foothold offset
    touchdown_depth_m: float = 0.0  # the arc ends this far below the lift-off height, so a lagging foot lands on time


def bezier(start: np.ndarray, end: np.ndarray, s: float, params: SwingParams) -> tuple[np.ndarray, np.ndarray]:
    """Position and d/ds at progress s in [0, 1] of the swing from `start` to `end` (world, m).

    Control points P0 = P1 = start, P2 = P3 = P4 = end, with P1 and P2 raised by
    lift_m; the Bernstein weights are written out because this runs every step.
    """
    s = min(max(float(s), 0.0), 1.0)
    r = 1.0 - s
    b0, b1, b2, b3, b4 = r**4, 4.0 * s * r**3, 6.0 * s * s * r * r, 4.0 * s**3 * r, s**4
    h1, h2 = params.lift_m
    position = (b0 + b1) * start + (b2 + b3 + b4) * end
    position[2] += b1 * h1 + b2 * h2
    # d/ds = 4 sum_i C(3, i) s^i r^(3-i) (P_{i+1} - P_i); only P2 - P1 moves horizontally
    velocity = (12.0 * s * r * r) * (end - start)
    velocity[2] += 4.0 * (r**3 * h1 + 3.0 * s * r * r * (h2 - h1) - 3.0 * s * s * r * h2)
    return position, velocity


def foothold_offset(
    v_xy: Sequence[float], v_cmd_xy: Sequence[float], stance_s: float, params: SwingParams
) -> tuple[float, float]:
    """Raibert offset (x, y) of the touchdown from the neutral foothold, heading frame.

    Half a stance ahead along the commanded velocity centres the stance under the
    hip; K (v - v_cmd) steps further out when the body is faster than commanded.
    Plain floats: this is 2-vector arithmetic for each swing leg every control step.
    """
    k = params.raibert_gain_s
    x, y = (
        min(max(k * (v - v_cmd) + 0.5 * stance_s * v_cmd, -clip), clip)
        for v, v_cmd, clip in zip(v_xy, v_cmd_xy, params.clip_m)
    )
    return x, y
