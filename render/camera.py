"""The filming camera: a fixed eye that turns to track a target path and zooms to keep the robot's size.

Pure numpy. The eye stays at one world point relative to the start; the look-at
point moves, and in the default `mode = "zoom"` so does the field of view, so that
the robot's projected length stays near `robot_share` of the panel's width as it
walks away or comes closer. `mode = "original"` keeps the original videos' fixed
field of view. The target path is a smoothed base path: for one clip the run's
own, for stimuli the mean over every strategy of a gait, so that all clips of a
gait (its traps included) are filmed from an identical camera path (see docs/render.md).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from spinestudy.config import ConfigModel, Float, load_config


class CameraSettings(ConfigModel):
    """The `[camera]` table of a camera file; but for `mode` and the zoom's keys, the original videos' values."""

    mode: Literal["zoom", "original"] = "zoom"  # "original": the fixed field of view (what `arm = "original"` films)
    eye_m: tuple[Float, Float, Float] = (1.68, 1.57, 1.22)  # relative to the start point on the ground
    look_at_offset_m: tuple[Float, Float, Float] = (0.0, 0.0, 0.0)  # added to the tracked target
    fov_deg: Annotated[Float, Field(ge=1.0, le=150.0)] = 40.0  # vertical; 30 (OSG's default) and 35 let the
    # passing robot overflow a 256 px panel (docs/render.md)
    smoothing_s: Annotated[Float, Field(ge=0.0)] = 0.5  # moving-average window of the tracked path; removes the bob
    robot_share: Annotated[Float, Field(gt=0.0, le=0.9)] = 0.6  # zoom: the robot's projected length / panel width
    zoom_smoothing_s: Annotated[Float, Field(ge=0.0)] = 1.0  # zoom: window over the length, longer than a stride
    near_m: Annotated[Float, Field(gt=0.0)] = 0.05
    far_m: Float = 60.0

    @model_validator(mode="after")
    def _clip_planes(self) -> CameraSettings:
        if not self.near_m < self.far_m:
            raise ValueError(f"camera needs 0 < near_m < far_m, not {self.near_m}, {self.far_m}")
        return self

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json")


class CameraFile(ConfigModel):
    camera: CameraSettings = CameraSettings()


def load_camera(path: Path) -> CameraSettings:
    """Read the `[camera]` table of a TOML file; every problem names the file and the key."""
    return load_config(path, CameraFile, "camera file").camera


def filming_camera(camera: CameraSettings, arm: str) -> CameraSettings:
    """The camera a study films with: the original's fixed field of view for the original arm
    (`[study] arm = "original"`) unless the camera file names its `mode`."""
    if arm == "original" and "mode" not in camera.model_fields_set:
        return camera.model_copy(update={"mode": "original"})
    return camera


def smooth_path(times: np.ndarray, points: np.ndarray, window_s: float) -> np.ndarray:
    """Centred moving average of (n, 3) points over window_s, shrinking at the ends."""
    if window_s <= 0 or len(times) < 2:
        return points.copy()
    half = window_s / 2.0 + 1e-9  # inclusive on both sides despite rounding in the time stamps
    cumulative = np.vstack([np.zeros((1, points.shape[1])), np.cumsum(points, axis=0)])
    low = np.searchsorted(times, times - half, side="left")
    high = np.searchsorted(times, times + half, side="right")
    return (cumulative[high] - cumulative[low]) / (high - low)[:, None]


def eye_position(camera: CameraSettings, start: np.ndarray) -> np.ndarray:
    """World eye: the start point's ground projection plus the eye offset."""
    return np.array([start[0], start[1], 0.0]) + np.asarray(camera.eye_m)


WORLD_UP = np.array([0.0, 0.0, 1.0])


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = WORLD_UP) -> np.ndarray:
    """World-to-camera 4x4 (OpenGL convention: the camera looks down its -z)."""
    forward = target - eye
    forward = forward / np.linalg.norm(forward)
    right = np.cross(forward, up)
    right = right / np.linalg.norm(right)
    true_up = np.cross(right, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = right, true_up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    return view


def perspective(fov_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    f = 1.0 / math.tan(math.radians(fov_deg) / 2.0)
    return np.array(
        [
            [f / aspect, 0.0, 0.0, 0.0],
            [0.0, f, 0.0, 0.0],
            [0.0, 0.0, (far + near) / (near - far), 2.0 * far * near / (near - far)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )


def panel_projection(
    camera: CameraSettings, width: int, height: int, panel_width: int, fov_deg: float | None = None
) -> np.ndarray:
    """The projection of the central panel_width columns of a width x height frame (0: the whole frame),
    at the camera's field of view or the zoom's `fov_deg`.

    An off-axis sub-frustum: a panel rendered with it is exactly the central crop
    of the full frame, so the renderer draws 2.5 times fewer pixels for a 256 of 640 px panel.
    """
    fov = camera.fov_deg if fov_deg is None else fov_deg
    projection = perspective(fov, width / height, camera.near_m, camera.far_m)
    if panel_width in (0, width):
        return projection
    left = (width - panel_width) // 2
    shift = (width - 2 * left - panel_width) / panel_width  # 0 unless the margins differ by a pixel
    crop = np.eye(4)
    crop[0, 0], crop[0, 3] = width / panel_width, 0.0
    projection = crop @ projection
    projection[0] += shift * projection[3]
    return projection


def project(view_projection: np.ndarray, point: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pixel (column, row from the top) of a world point."""
    clip = view_projection @ np.append(point, 1.0)
    ndc = clip[:3] / clip[3]
    return np.array([(ndc[0] + 1.0) / 2.0 * width, (1.0 - ndc[1]) / 2.0 * height])


MAX_ZOOM_FOV_DEG = 120.0  # a wider view than this distorts the robot more than its size helps


def zoom_fov(
    times: np.ndarray, lengths_px: np.ndarray, fov_deg: float, target_px: float, window_s: float
) -> np.ndarray:
    """Per frame, the vertical field of view that shows a robot `lengths_px` long at `fov_deg` as `target_px`.

    Image offsets from the view's axis scale exactly with 1 / tan(fov / 2), so a length
    measured at one field of view gives the one that makes it any other. The lengths are
    smoothed over `window_s` first: the zoom follows the distance, not the legs' swing.
    """
    smoothed = smooth_path(times, np.asarray(lengths_px, dtype=float)[:, None], window_s)[:, 0]
    half = np.tan(math.radians(fov_deg) / 2.0) * smoothed / target_px
    return np.minimum(np.degrees(2.0 * np.arctan(half)), MAX_ZOOM_FOV_DEG)
