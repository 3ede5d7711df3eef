"""Swing-foot trajectories: a Bezier arc from lift-off to a Raibert-style foothold.

The arc is the original's degree-4 Bezier with control points start, start, end,
end, end, the second and third raised by `lift_m`: the lift is front-loaded, so the
foot clears the ground early and lands nearly vertically.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_BINOMIAL = np.array([1.0, 4.0, 6.0, 4.0, 1.0])


@dataclass(frozen=True)
class SwingParams:
    lift_m: tuple[float, float] = (0.03, 0.05)  # z raise of control points 1 and 2
    raibert_gain_s: float = 0.101  # K in K (v - v_cmd)
    clip_m: tuple[float, float] = (0.055, 0.015)  # |x|, |y| limit of the foothold offset


def bezier(start: np.ndarray, end: np.ndarray, s: float, params: SwingParams) -> tuple[np.ndarray, np.ndarray]:
    """Position and d/ds at progress s in [0, 1] of the swing from `start` to `end` (world, m)."""
    lift = np.array([0.0, *params.lift_m, 0.0, 0.0])
    points = np.array([start, start, end, end, end], dtype=float)
    points[:, 2] += lift
    s = float(np.clip(s, 0.0, 1.0))
    i = np.arange(5)
    weights = _BINOMIAL * s**i * (1.0 - s) ** (4 - i)
    # derivative of a degree-4 Bezier: 4 sum_i C(3, i) s^i (1-s)^(3-i) (P_{i+1} - P_i)
    j = np.arange(4)
    d_weights = 4.0 * np.array([1.0, 3.0, 3.0, 1.0]) * s**j * (1.0 - s) ** (3 - j)
    return weights @ points, d_weights @ np.diff(points, axis=0)


def foothold_offset(v_xy: np.ndarray, v_cmd_xy: np.ndarray, stance_s: float, params: SwingParams) -> np.ndarray:
    """Raibert offset (x, y) of the touchdown from the neutral foothold, heading frame.

    Half a stance ahead along the commanded velocity centres the stance under the
    hip; K (v - v_cmd) steps further out when the body is faster than commanded.
    """
    offset = params.raibert_gain_s * (np.asarray(v_xy) - v_cmd_xy) + 0.5 * stance_s * np.asarray(v_cmd_xy)
    clip = np.asarray(params.clip_m)
    return np.clip(offset, -clip, clip)
