"""The robot's triangles, built once: ESTER's visual meshes, or the model's primitive shapes.

Pure numpy. The robot becomes one indexed vertex buffer in link frames, tagged
with the link index, so a frame only uploads one 4x4 matrix per link; colour
and shine come from the part alone, so no strategy looks different from another.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cache
from typing import Literal

import numpy as np

from render.visuals import LinkMesh, Material, load_visuals, robot_meshes
from sim.control.model import RobotModel, Shape

RobotLook = Literal["meshes", "boxes"]
# the material (render/visuals.py's file) of each of the model's shape parts: one scheme for every strategy
SHAPE_MATERIALS = {"trunk": "trunk", "head": "head", "leg": "shank", "foot": "foot"}
SPHERE_STACKS, SPHERE_SLICES = 12, 24
CYLINDER_SLICES = 24
VERTEX_FLOATS = 12  # position (3), normal (3), colour (3), specular (1), shininess (1), link index (1)


@dataclass(frozen=True)
class RobotGeometry:
    """What the renderer uploads once: the robot's triangles in link frames, tagged with the link index."""

    link_names: tuple[str, ...]
    vertices: np.ndarray  # (n, VERTEX_FLOATS) float32
    indices: np.ndarray  # (3t,) uint32 triangle corners
    bounds: dict[str, np.ndarray]  # link -> (2, 3) bounding box of its visuals in the link frame
    shadow_caster: RobotGeometry | None = None  # what the shadow map is drawn from; None: this geometry itself

    @property
    def triangles(self) -> int:
        return len(self.indices) // 3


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
        [
            np.outer(np.sin(theta), np.cos(phi)),
            np.outer(np.sin(theta), np.sin(phi)),
            np.outer(np.cos(theta), np.ones_like(phi)),
        ],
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
    low: np.ndarray = ring + [0, 0, -0.5]
    high: np.ndarray = ring + [0, 0, 0.5]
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


def _rows(positions: np.ndarray, normals: np.ndarray, material: Material, link: int) -> np.ndarray:
    n = len(positions)
    surface = np.broadcast_to([*material.colour, material.specular, material.shininess], (n, 5))
    return np.hstack([positions, normals, surface, np.full((n, 1), float(link))])


def robot_geometry(model: RobotModel, look: RobotLook = "meshes") -> RobotGeometry:
    """The robot as one indexed vertex buffer in link frames, for either look.

    `meshes`: ESTER's visual meshes where a link has one, the closed ones (the
    shanks) decimated (visuals.toml `closed_share`), and the model's primitive
    shapes elsewhere (the foot spheres); its shadow caster is the shipped meshes
    decimated (`shadow_share`). `boxes`: the model's primitive shapes only, which
    are also its collision geometry, and their own shadow caster.
    """
    if look == "boxes":
        return _geometry(model, {}, None)
    visuals = load_visuals()
    caster = welded(_geometry(model, {m.link: m for m in robot_meshes(keep=visuals.shadow_share)}, None))
    return _geometry(model, {m.link: m for m in robot_meshes(closed_keep=visuals.closed_share)}, caster)


def welded(geometry: RobotGeometry) -> RobotGeometry:
    """The geometry with one vertex per distinct (position, link): for a pass that draws depth only.

    The crease split gives a corner one vertex per side of an edge, and the
    shadow caster needs no normals, so about a third of its vertices remain for
    llvmpipe to shade; the triangles, and so the pixels, are the same. A welded
    vertex keeps the first of its rows, and the vertices keep the order in which
    the triangles first use them, so the vertex cache sees the same locality.
    """
    key = np.ascontiguousarray(geometry.vertices[:, [0, 1, 2, 11]])
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    corners = inverse.ravel()[geometry.indices]  # each corner's welded vertex
    used, first_use = np.unique(corners, return_index=True)
    order = used[np.argsort(first_use)]  # the welded vertices in the order of their first use
    rank = np.empty(len(first), dtype=np.int64)
    rank[order] = np.arange(len(order))
    return replace(geometry, vertices=geometry.vertices[first[order]], indices=rank[corners].astype(np.uint32))


def _geometry(model: RobotModel, meshes: dict[str, LinkMesh], caster: RobotGeometry | None) -> RobotGeometry:
    materials = load_visuals().materials
    names = tuple(model.links)
    chunks: list[np.ndarray] = []
    indices: list[np.ndarray] = []
    bounds: dict[str, np.ndarray] = {}
    count = 0
    for index, name in enumerate(names):
        parts: list[np.ndarray] = []
        if name in meshes:
            mesh = meshes[name]
            parts.append(_rows(mesh.positions, mesh.normals, mesh.material, index))
            indices.append(mesh.triangles.ravel() + count)
            count += len(mesh.positions)
        else:
            for shape in model.links[name].shapes:
                positions, normals = shape_triangles(shape)
                parts.append(_rows(positions, normals, materials[SHAPE_MATERIALS[shape.part]], index))
                indices.append(np.arange(count, count + len(positions)))
                count += len(positions)
        if parts:
            chunks.extend(parts)
            points = np.concatenate([part[:, :3] for part in parts])
            bounds[name] = np.array([points.min(axis=0), points.max(axis=0)])
    vertices, corners = np.concatenate(chunks).astype(np.float32), np.concatenate(indices).astype(np.uint32)
    return RobotGeometry(names, vertices, corners, bounds, caster)
