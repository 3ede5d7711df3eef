"""Which triangles of a mesh can be seen, and from which side: an ID render from many directions.

ESTER's STL files are CAD exports: a tenth of their triangles are wound inwards
and a sixth lie inside the part where no camera can see them. llvmpipe spends
about 0.25 µs setting up every triangle, visible or not, so the renderer wants
each triangle once, facing out, and culls back faces. This module looks at a
mesh from SURVEY_DIRECTIONS directions spread over the sphere (orthographic,
with a depth buffer) drawing each triangle's index and whether its front or
back is seen, and counts the pixels per triangle and side. A triangle seen on
neither side is dropped, one seen mostly from behind is turned round, and one
seen from both sides (a thin sheet) is kept both ways round.

The survey takes a few seconds for the robot, so its result is cached on disk
by the mesh's contents (`SPINESTUDY_CACHE`, else ~/.cache/spinestudy).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from render.camera import look_at
from render.gl import OffscreenContext, compile_program, shader_source, vertex_array
from spinestudy.files import write_atomic

SURVEY_DIRECTIONS = 96
SURVEY_PIXELS = 512  # per side: about a fifth of a millimetre per pixel on a 10 cm part
MIN_PIXELS = 3  # a triangle seen in fewer pixels than this over all directions is never visible on screen
TWO_SIDED_SHARE = 0.2  # a triangle whose lesser side has this share of its pixels is seen both ways round
SURVEY_VERSION = 1
CACHE_ENV = "SPINESTUDY_CACHE"


def sphere_directions(count: int) -> np.ndarray:
    """(count, 3) unit vectors spread evenly over the sphere (a Fibonacci lattice)."""
    i = np.arange(count) + 0.5
    polar = np.arccos(1.0 - 2.0 * i / count)
    azimuth = np.pi * (1.0 + 5.0**0.5) * i
    return np.column_stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)])


def survey(positions: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels in which each triangle was seen from the front and from the back: two (t,) int arrays."""
    if len(triangles) >= 1 << 23:
        raise ValueError("too many triangles for a 23-bit index")
    centre = (positions.min(axis=0) + positions.max(axis=0)) / 2.0
    radius = float(np.linalg.norm(positions - centre, axis=1).max()) * 1.01
    front = np.zeros(len(triangles), dtype=np.int64)
    back = np.zeros(len(triangles), dtype=np.int64)
    with OffscreenContext(SURVEY_PIXELS, SURVEY_PIXELS) as context:
        GL = context.GL
        program = compile_program(GL, shader_source({}, "visibility.vert"), shader_source({}, "visibility.frag"))
        location = GL.glGetUniformLocation(program, "u_view_projection")
        vao = vertex_array(GL, positions[triangles].reshape(-1, 3), ((0, 3),))
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glClearColor(0.0, 0.0, 0.0, 0.0)
        # orthographic from 2r away: the part's bounding sphere spans [r, 3r] ahead of the eye, mapped to depth [-1, 1]
        projection = np.diag([1.0 / radius, 1.0 / radius, -1.0 / radius, 1.0])
        projection[2, 3] = -2.0
        for direction in sphere_directions(SURVEY_DIRECTIONS):
            up = np.array([0.0, 0.0, 1.0]) if abs(direction[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
            view = look_at(centre + 2.0 * radius * direction, centre, up)
            GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
            GL.glUseProgram(program)
            GL.glUniformMatrix4fv(location, 1, True, np.ascontiguousarray(projection @ view, dtype=np.float32))
            GL.glBindVertexArray(vao)
            GL.glDrawArrays(GL.GL_TRIANGLES, 0, 3 * len(triangles))
            pixels = context.read_rgb().astype(np.int64)
            ids = pixels[..., 0] | (pixels[..., 1] << 8) | ((pixels[..., 2] & 127) << 16)
            seen = ids > 0
            facing = (pixels[..., 2] & 128) > 0
            front += np.bincount(ids[seen & facing] - 1, minlength=len(triangles))
            back += np.bincount(ids[seen & ~facing] - 1, minlength=len(triangles))
    return front, back


def outward_triangles(front: np.ndarray, back: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """The visible triangles, each wound so that its seen side is its front; two-sided ones twice."""
    seen = front + back >= MIN_PIXELS
    flip = back > front
    kept = np.where(flip[:, None], triangles[:, ::-1], triangles)[seen]
    lesser = np.minimum(front, back)[seen]
    both = lesser >= TWO_SIDED_SHARE * (front + back)[seen]
    return np.concatenate([kept, kept[both][:, ::-1]])


def _cache_dir() -> Path:
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "spinestudy") / "visibility"


def surveyed_triangles(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """`outward_triangles` of the mesh, from the on-disk cache when this mesh was surveyed before."""
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    triangles = np.ascontiguousarray(triangles, dtype=np.int64)
    key = hashlib.sha256(
        positions.tobytes() + triangles.tobytes() + repr((SURVEY_VERSION, SURVEY_DIRECTIONS, SURVEY_PIXELS)).encode()
    ).hexdigest()[:24]
    path = _cache_dir() / f"{key}.npz"
    try:
        with np.load(path) as cached:
            front, back = cached["front"], cached["back"]
    except (OSError, ValueError, KeyError):
        front, back = survey(positions, triangles)

        def save(partial: Path) -> None:
            with partial.open("wb") as handle:
                np.savez(handle, front=front, back=back)

        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(path, save)
        except OSError:  # a read-only home: survey again next time
            pass
    return outward_triangles(front, back, triangles)
