"""Whether a run counts: it must not fall, must stay on the commanded path and must follow its command.

A run that stays on its feet but cannot keep up is not a sample of the commanded gait, so
any of these makes it unstable (meta.json `stable` false, `unstable_reason` the kind):

| kind | when |
|---|---|
| `fell` | the run loop stopped on a fall (base low, tilted past 60°, or the body on the ground) |
| `off-path` | the base strayed more than 0.2 m from the commanded path (the original study's abort criterion) |
| `too-slow` | the steady-window mean forward speed is below 85 % of the command |
| `yaw-rate-error` | the steady-window mean yaw rate is off the command by more than 20 % of it |

The commanded path integrates the logged (ramped) body-frame commands from the first pose,
as the original did with its cmd_pos. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PATH_TOLERANCE_M = 0.2
MIN_SPEED_SHARE = 0.85
MAX_YAW_RATE_ERROR = 0.2
KINDS = ("fell", "off-path", "too-slow", "yaw-rate-error")


@dataclass(frozen=True)
class Verdict:
    kind: str  # one of KINDS
    detail: str  # one line with the numbers


def commanded_path(
    t: np.ndarray, xy0: np.ndarray, yaw0: float, cmd_vx: np.ndarray, cmd_wz: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Commanded xy (n, 2) and heading (n,) at each row: the body-frame commands integrated from the first pose.

    The command at a row holds until the next row (the controller's zero-order hold); each step
    follows the chord of its short arc, along the mid heading.
    """
    dt = np.diff(t, append=t[-1])
    heading = yaw0 + np.concatenate(([0.0], np.cumsum(cmd_wz * dt)[:-1]))
    mid = heading + 0.5 * cmd_wz * dt
    steps = (cmd_vx * dt)[:, None] * np.column_stack((np.cos(mid), np.sin(mid)))
    return np.asarray(xy0, dtype=float) + np.concatenate((np.zeros((1, 2)), np.cumsum(steps, axis=0)[:-1])), heading


def path_error(t: np.ndarray, xy: np.ndarray, yaw0: float, cmd_vx: np.ndarray, cmd_wz: np.ndarray) -> np.ndarray:
    """Distance (n,) of the base from the commanded path."""
    path, _ = commanded_path(t, xy[0], yaw0, cmd_vx, cmd_wz)
    distance: np.ndarray = np.linalg.norm(xy - path, axis=1)
    return distance


def judge(
    fall_reason: str | None,
    max_path_error: float,
    cmd_vx: float,
    cmd_wz: float,
    mean_vx: float | None,
    mean_wz: float | None,
) -> Verdict | None:
    """The first criterion a run fails, in the order of KINDS; None for a stable run."""
    if fall_reason is not None:
        return Verdict("fell", fall_reason)
    if max_path_error > PATH_TOLERANCE_M:
        return Verdict("off-path", f"{max_path_error:.3f} m from the commanded path (limit {PATH_TOLERANCE_M} m)")
    if mean_vx is None or mean_wz is None:  # no steady window: the command was never reached
        return None
    if cmd_vx != 0.0 and mean_vx * np.sign(cmd_vx) < MIN_SPEED_SHARE * abs(cmd_vx):
        return Verdict(
            "too-slow", f"mean speed {mean_vx:.3f} m/s is below {MIN_SPEED_SHARE:.0%} of the {cmd_vx:g} m/s command"
        )
    if cmd_wz != 0.0 and abs(mean_wz - cmd_wz) > MAX_YAW_RATE_ERROR * abs(cmd_wz):
        error = abs(mean_wz - cmd_wz) / abs(cmd_wz)
        return Verdict(
            "yaw-rate-error",
            f"mean yaw rate {mean_wz:.3f} rad/s is {error:.0%} off the {cmd_wz:g} rad/s command "
            f"(limit {MAX_YAW_RATE_ERROR:.0%})",
        )
    return None
