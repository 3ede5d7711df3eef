"""Where the robot is on screen: its links' bounding boxes projected through the camera.

Pure numpy. The renderer uses the projected boxes to multisample only the
robot's window; the stimuli check that the robot stays inside its panel on
every frame. A box is a conservative outline: the robot lies inside the hull
of its boxes' corners.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from render.meshes import RobotGeometry

WINDOW_PAD_PX = 2  # the window also covers the resolve's neighbourhood of the silhouette


@dataclass(frozen=True)
class LinkBoxes:
    """The eight corners of every drawn link's bounding box, in that link's frame."""

    links: np.ndarray  # (k,) indices into the renderer's link order
    corners: np.ndarray  # (k, 8, 3)


def link_corners(geometry: RobotGeometry) -> LinkBoxes:
    indices = [i for i, name in enumerate(geometry.link_names) if name in geometry.bounds]
    signs = np.array([[(c >> axis) & 1 for axis in range(3)] for c in range(8)])
    corners = [
        np.where(signs, geometry.bounds[geometry.link_names[i]][1], geometry.bounds[geometry.link_names[i]][0])
        for i in indices
    ]
    return LinkBoxes(np.array(indices), np.array(corners))


def clip_corners(view_projection: np.ndarray, link_poses: np.ndarray, boxes: LinkBoxes) -> np.ndarray:
    """(k * 8, 4) clip coordinates of every box corner, given (links, 4, 4) world link poses."""
    poses = link_poses[boxes.links]  # (k, 4, 4)
    world = np.einsum("kij,kcj->kci", poses[:, :3, :3], boxes.corners) + poses[:, None, :3, 3]
    homogeneous = np.concatenate([world.reshape(-1, 3), np.ones((world.shape[0] * 8, 1))], axis=1)
    return homogeneous @ np.asarray(view_projection).T


def screen_extent(
    view_projection: np.ndarray, link_poses: np.ndarray, boxes: LinkBoxes, width: int, height: int
) -> np.ndarray | None:
    """(left, top, right, bottom) in pixels from the image's top-left corner, or None if a corner is behind the eye."""
    clip = clip_corners(view_projection, link_poses, boxes)
    if np.any(clip[:, 3] <= 1e-9):
        return None
    ndc = clip[:, :2] / clip[:, 3:]
    columns = (ndc[:, 0] + 1.0) / 2.0 * width
    rows = (1.0 - ndc[:, 1]) / 2.0 * height
    return np.array([columns.min(), rows.min(), columns.max(), rows.max()])


def outline_extents(
    view_projections: np.ndarray, link_poses: np.ndarray, boxes: LinkBoxes, width: int, height: int
) -> np.ndarray:
    """(frames, 4) `screen_extent` of every frame, given (frames, 4, 4) view-projections and
    (frames, links, 4, 4) world link poses; a row is NaN where a corner is behind the eye."""
    poses = link_poses[:, boxes.links]  # (n, k, 4, 4)
    world = np.einsum("nkij,kcj->nkci", poses[:, :, :3, :3], boxes.corners) + poses[:, :, None, :3, 3]
    points = world.reshape(len(poses), -1, 3)
    clip = np.einsum("nij,nmj->nmi", view_projections[:, :, :3], points) + view_projections[:, None, :, 3]
    behind = np.any(clip[:, :, 3] <= 1e-9, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc = clip[:, :, :2] / clip[:, :, 3:]
    columns = (ndc[:, :, 0] + 1.0) / 2.0 * width
    rows = (1.0 - ndc[:, :, 1]) / 2.0 * height
    extents = np.stack([columns.min(axis=1), rows.min(axis=1), columns.max(axis=1), rows.max(axis=1)], axis=1)
    extents[behind] = np.nan
    return extents


def robot_window(
    view_projection: np.ndarray, link_poses: np.ndarray, boxes: LinkBoxes, width: int, height: int
) -> tuple[int, int, int, int] | None:
    """(left, bottom, right, top) GL pixel rectangle around the robot, clamped to the image;
    None if it is off screen."""
    extent = screen_extent(view_projection, link_poses, boxes, width, height)
    if extent is None:  # part of the robot is behind the eye: the projection of its boxes is unbounded
        return 0, 0, width, height
    left, top, right, bottom = extent
    window = (
        max(0, int(np.floor(left)) - WINDOW_PAD_PX),
        max(0, height - int(np.ceil(bottom)) - WINDOW_PAD_PX),
        min(width, int(np.ceil(right)) + WINDOW_PAD_PX),
        min(height, height - int(np.floor(top)) + WINDOW_PAD_PX),
    )
    return window if window[0] < window[2] and window[1] < window[3] else None
