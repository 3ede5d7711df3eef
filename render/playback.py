"""A run's logged motion resampled to video frames: base pose and joint angles -> link poses.

Pure numpy. The simulator logs faster than any video rate; frames take the
linear interpolation between the two nearest log rows (angles unwrapped first,
so a yaw crossing ±π does not spin the robot).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from render.camera import CameraSettings, smooth_path
from sim.control.model import ACTUATED, SPINE_JOINTS, RobotModel
from sim.control.rotation import rpy_to_matrix, transform

_SPINE_COLUMNS = [ACTUATED.index(name) for name in SPINE_JOINTS]


@dataclass(frozen=True)
class Motion:
    """What the renderer needs of a run log, one row per sample."""

    t: np.ndarray  # (n,) s
    base_pos: np.ndarray  # (n, 3) world, m
    base_rpy: np.ndarray  # (n, 3) rad; R = Rz(yaw)·Ry(pitch)·Rx(roll)
    q: np.ndarray  # (n, 16) ACTUATED order, rad

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0])


def frame_times(duration_s: float, fps: int, start_s: float = 0.0) -> np.ndarray:
    """Times of the frames of a clip that lasts duration_s (to the nearest frame)."""
    return start_s + np.arange(max(1, round(duration_s * fps))) / fps


def resample(motion: Motion, times: np.ndarray) -> Motion:
    """The motion at the given times; outside the log it holds the first or last row."""

    def at(values: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(times, motion.t, column) for column in values.T], axis=1)

    return Motion(
        t=np.asarray(times, dtype=float),
        base_pos=at(motion.base_pos),
        base_rpy=at(np.unwrap(motion.base_rpy, axis=0)),
        q=at(np.unwrap(motion.q, axis=0)),
    )


def base_transform(pos: np.ndarray, rpy: np.ndarray) -> np.ndarray:
    return transform(rpy_to_matrix(*rpy), pos)


def link_pose_stack(
    model: RobotModel, names: tuple[str, ...], pos: np.ndarray, rpy: np.ndarray, q: np.ndarray
) -> np.ndarray:
    """(links, 4, 4) world poses in the order of `names` for one sample."""
    poses = model.link_poses(base_transform(pos, rpy), q)
    return np.stack([poses[name] for name in names])


def link_pose_frames(model: RobotModel, names: tuple[str, ...], motion: Motion, spine: bool = True) -> np.ndarray:
    """(samples, links, 4, 4) world poses of every sample; `spine=False` zeroes the spine joints
    (the same base pose and legs, the chassis straight), which shows what the spine alone moves."""
    q = motion.q if spine else np.where(np.isin(np.arange(len(ACTUATED)), _SPINE_COLUMNS), 0.0, motion.q)
    return np.stack(
        [link_pose_stack(model, names, motion.base_pos[i], motion.base_rpy[i], q[i]) for i in range(len(motion.t))]
    )


def tracking_path(motion: Motion, camera: CameraSettings) -> np.ndarray:
    """Where the camera looks at each sample: the smoothed base path plus the look-at offset."""
    return smooth_path(motion.t, motion.base_pos, camera.smoothing_s) + np.asarray(camera.look_at_offset_m)
