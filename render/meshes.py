"""Triangle meshes of the robot's primitive shapes, built once from the robot model.

Pure numpy. The robot becomes one vertex buffer in link frames, tagged with the
link index, so a frame only uploads one 4x4 matrix per link; colour comes from
the shape's part alone, so no strategy looks different from another.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from sim.model import RobotModel, Shape

# linear RGB per part: one scheme for every strategy
PART_COLOURS: dict[str, tuple[float, float, float]] = {
    "trunk": (0.80, 0.36, 0.10),
    "head": (0.92, 0.55, 0.22),
    "leg": (0.16, 0.17, 0.19),
    "foot": (0.04, 0.04, 0.04),
}
SPHERE_STACKS, SPHERE_SLICES = 12, 24
CYLINDER_SLICES = 24
VERTEX_FLOATS = 10  # position (3), normal (3), colour (3), link index (1)


def _quads_to_triangles(quads: np.ndarray) -> np.ndarray:
    """(n, 4, k) counter-clockwise quads -> (2n*3, k) triangle corners."""
    return quads[:, [0, 1, 2, 0, 2, 3]].reshape(-1, quads.shape[-1])


@cache
def unit_box() -> tuple[np.ndarray, np.ndarray]:
    """Cube of side 1 centred at the origin: (positions, normals), flat-shaded triangles."""
    quads, normals = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u = np.roll(np.eye(3)[axis], 1 if sign > 0 else 2)
            v = np.cross(n, u)
            quads.append([0.5 * (n + a * u + b * v) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
            normals.append([n] * 4)
    return _quads_to_triangles(np.array(quads)), _quads_to_triangles(np.array(normals))


@cache
def unit_sphere() -> tuple[np.ndarray, np.ndarray]:
    """Sphere of radius 1: (positions, normals), smooth-shaded triangles."""
    theta = np.linspace(0.0, np.pi, SPHERE_STACKS + 1)
    phi = np.linspace(0.0, 2.0 * np.pi, SPHERE_SLICES + 1)
    grid = np.stack(
        [np.outer(np.sin(theta), np.cos(phi)), np.outer(np.sin(theta), np.sin(phi)), np.outer(np.cos(theta), np.ones_like(phi))],
        axis=-1,
    )
    quads = np.stack([grid[1:, :-1], grid[1:, 1:], grid[:-1, 1:], grid[:-1, :-1]], axis=2).reshape(-1, 4, 3)
    corners = _quads_to_triangles(quads)
    return corners, corners.copy()


@cache
def unit_cylinder() -> tuple[np.ndarray, np.ndarray]:
    """Cylinder of radius 1 and length 1 along z, centred at the origin, with caps."""
    phi = np.linspace(0.0, 2.0 * np.pi, CYLINDER_SLICES + 1)
    ring = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=-1)
    low, high = ring + [0, 0, -0.5], ring + [0, 0, 0.5]
    side = np.stack([low[:-1], low[1:], high[1:], high[:-1]], axis=1)
    side_normals = np.stack([ring[:-1], ring[1:], ring[1:], ring[:-1]], axis=1)
    positions, normals = [_quads_to_triangles(side)], [_quads_to_triangles(side_normals)]
    for z, rim in ((0.5, high), (-0.5, low)):
        centre = np.array([0.0, 0.0, z])
        a, b = (rim[:-1], rim[1:]) if z > 0 else (rim[1:], rim[:-1])
        fan = np.stack([np.broadcast_to(centre, a.shape), a, b], axis=1).reshape(-1, 3)
        positions.append(fan)
        normals.append(np.broadcast_to([0.0, 0.0, np.sign(z)], fan.shape))
    return np.concatenate(positions), np.concatenate(normals)


def shape_triangles(shape: Shape) -> tuple[np.ndarray, np.ndarray]:
    """A shape's triangles in its link frame: (positions, unit normals)."""
    if shape.kind == "box":
        positions, normals = unit_box()
        scale = np.asarray(shape.size, dtype=float)
    elif shape.kind == "sphere":
        positions, normals = unit_sphere()
        scale = np.full(3, shape.size[0])
    elif shape.kind == "cylinder":
        positions, normals = unit_cylinder()
        radius, length = shape.size
        scale = np.array([radius, radius, length])
    else:
        raise ValueError(f"unknown shape kind {shape.kind!r}")
    rotation, offset = shape.origin[:3, :3], shape.origin[:3, 3]
    scaled_normals = normals / scale  # inverse transpose of the scale keeps normals perpendicular
    scaled_normals /= np.linalg.norm(scaled_normals, axis=1, keepdims=True)
    return positions * scale @ rotation.T + offset, scaled_normals @ rotation.T


def robot_vertices(model: RobotModel) -> tuple[tuple[str, ...], np.ndarray]:
    """The link order and the robot's interleaved vertex array (n, VERTEX_FLOATS), float32."""
    names = tuple(model.links)
    chunks = []
    for index, name in enumerate(names):
        for shape in model.links[name].shapes:
            positions, normals = shape_triangles(shape)
            colour = np.broadcast_to(PART_COLOURS[shape.part], positions.shape)
            link = np.full((len(positions), 1), float(index))
            chunks.append(np.hstack([positions, normals, colour, link]))
    return names, np.concatenate(chunks).astype(np.float32)
