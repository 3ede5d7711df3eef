"""Which of the robot's triangles can face the eye (or the sun) in a frame, decided on the CPU.

Pure numpy. llvmpipe shades every vertex of a draw and sets up every triangle
before it culls the back faces, and in any frame about half of the robot's
triangles face away from the eye, and half face away from the sun in the shadow
pass. A plane per triangle in its link frame tells which side a point is on, so
each pass draws only the triangles that may face it: the same pixels, with a
margin (`MARGIN_M`) that keeps the triangles seen nearly edge-on for OpenGL's own
culling to decide.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from render.meshes import RobotGeometry

MARGIN_M = 1e-5  # a triangle whose plane passes within 10 µm of the eye is kept: float32 rounding stays well below
FLAT_M2 = 1e-12  # twice the area below which a triangle has no reliable normal (a sphere's pole): always kept


@dataclass(frozen=True)
class TrianglePlanes:
    """Every triangle's plane in its link frame; triangles are grouped by link in link order."""

    planes: np.ndarray  # (t, 4) float32: unit normal (counter-clockwise side) and -normal · corner;
    # (0, 0, 0, 1) for a degenerate triangle, so that it is always kept
    ranges: tuple[tuple[int, int, int], ...]  # (link, first, end) triangle ranges of the links that have any
    corners: np.ndarray  # (t, 3) uint32 vertex indices


def triangle_planes(geometry: RobotGeometry) -> TrianglePlanes:
    corners = geometry.indices.reshape(-1, 3)
    links = geometry.vertices[corners[:, 0], 11].astype(np.int64)
    if np.any(np.diff(links) < 0):
        raise ValueError("the robot's triangles are not grouped by link")
    points = geometry.vertices[corners, :3].astype(np.float64)
    cross = np.cross(points[:, 1] - points[:, 0], points[:, 2] - points[:, 0])
    length = np.linalg.norm(cross, axis=1)
    flat = length < FLAT_M2
    normals = np.where(flat[:, None], 0.0, cross / np.where(flat, 1.0, length)[:, None])
    offsets = np.where(flat, 1.0, -(normals * points[:, 0]).sum(axis=1))
    ends = np.cumsum(np.bincount(links, minlength=len(geometry.link_names)))
    ranges = tuple(
        (k, int(end - count), int(end))
        for k, (end, count) in enumerate(zip(ends, np.diff(ends, prepend=0), strict=True))
        if count
    )
    planes = np.column_stack([normals, offsets]).astype(np.float32)
    return TrianglePlanes(planes, ranges, np.ascontiguousarray(corners, dtype=np.uint32))


def _kept(planes: TrianglePlanes, local: np.ndarray) -> np.ndarray:
    """The corners of the triangles whose signed distance to `local` (links, 4), a homogeneous point or
    direction in each link frame, is above -MARGIN_M; a loop of small products beats one big gather."""
    side = np.empty(len(planes.planes), dtype=np.float32)
    for link, first, end in planes.ranges:
        np.dot(planes.planes[first:end], local[link], out=side[first:end])
    return np.compress(side > -MARGIN_M, planes.corners, axis=0).ravel()


def facing_point(planes: TrianglePlanes, link_poses: np.ndarray, point: np.ndarray) -> np.ndarray:
    """(3k,) uint32 corners of the triangles whose front may be seen from a world point (the eye)."""
    rotations, origins = link_poses[:, :3, :3], link_poses[:, :3, 3]
    local = np.ones((len(link_poses), 4), dtype=np.float32)
    local[:, :3] = np.einsum("kji,kj->ki", rotations, point - origins)  # the point in each link frame
    return _kept(planes, local)


def facing_direction(planes: TrianglePlanes, link_poses: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(3k,) uint32 corners of the triangles whose front may be seen from infinitely far along a world
    direction (the sun's orthographic view)."""
    local = np.zeros((len(link_poses), 4), dtype=np.float32)
    local[:, :3] = np.einsum("kji,j->ki", link_poses[:, :3, :3], direction)
    return _kept(planes, local)
