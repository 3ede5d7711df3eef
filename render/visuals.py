"""ESTER's visual meshes: STL files placed in the link frames, with smooth normals split at creases.

The STL files and `visuals.toml` live in `sim/robot/meshes/` (ESTER's own meshes,
MIT licence, see THIRD_PARTY_NOTICES.md). trimesh reads the files and merges
their duplicated corners; the normals are computed here per triangle corner
from the neighbouring faces within the crease angle. trimesh's own
`smooth_shade` groups faces into smoothly connected patches instead, and a
patch that wraps round to meet itself at a sharp edge (a filleted block) would
average across that edge. Which triangles are kept, and which way round, comes from render/visibility.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from pydantic import Field

from render.visibility import surveyed_triangles
from sim.control.model import ROBOT_FILE
from sim.control.rotation import rpy_to_matrix, transform
from spinestudy.config import ConfigModel, Float, Str, load_config
from spinestudy.errors import SpineStudyError

if TYPE_CHECKING:
    import trimesh  # with scipy.spatial, 1 s to import: loaded by the functions that read meshes

MESH_DIR = ROBOT_FILE.parent / "meshes"
VISUALS_FILE = MESH_DIR / "visuals.toml"
DEGENERATE_AREA_M2 = 1e-10  # 0.01 mm x 0.01 mm: triangles below this are dropped, never visible


class Material(ConfigModel):
    colour: tuple[Float, Float, Float]  # linear RGB albedo
    specular: Float = Field(ge=0)  # Blinn-Phong strength
    shininess: Float = Field(gt=0)  # Blinn-Phong exponent


class Visual(ConfigModel):
    link: Str
    mesh: Str  # path below the meshes folder
    scale: tuple[Float, Float, Float]  # file units to m; a negative axis mirrors the mesh
    xyz: tuple[Float, Float, Float] = (0.0, 0.0, 0.0)  # m, visual origin in the link frame
    rpy: tuple[Float, Float, Float] = (0.0, 0.0, 0.0)  # rad
    material: Str


class VisualsFile(ConfigModel):
    crease_deg: Float = Field(gt=0, lt=180)
    shadow_share: Float = Field(gt=0, le=1)  # share of the triangles the decimated shadow caster keeps
    closed_share: Float = Field(gt=0, le=1)  # share of its triangles a closed mesh is drawn with (see link_mesh)
    materials: dict[Str, Material]
    visuals: tuple[Visual, ...]


@dataclass(frozen=True)
class LinkMesh:
    """One link's visual mesh in its link frame, ready to draw as indexed smooth triangles."""

    link: str
    positions: np.ndarray  # (v, 3) m
    normals: np.ndarray  # (v, 3) unit; corners at a crease have one vertex per side
    triangles: np.ndarray  # (t, 3) vertex indices, counter-clockwise seen from outside
    material: Material

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) axis-aligned bounding box in the link frame."""
        return np.array([self.positions.min(axis=0), self.positions.max(axis=0)])


@cache
def load_visuals(path: Path = VISUALS_FILE) -> VisualsFile:
    visuals = load_config(path, VisualsFile, "visual mesh file")
    for visual in visuals.visuals:
        if visual.material not in visuals.materials:
            raise SpineStudyError(f"{path}: link {visual.link!r} names an unknown material {visual.material!r}")
    return visuals


def visual_transform(visual: Visual) -> np.ndarray:
    """4x4 from file coordinates to the link frame: origin · rotation · scale (URDF's order)."""
    placed = transform(rpy_to_matrix(*visual.rpy), np.array(visual.xyz))
    return placed @ np.diag([*visual.scale, 1.0])


@cache
def read_stl(path: Path) -> trimesh.Trimesh:
    import trimesh

    try:
        mesh = trimesh.load_mesh(path, file_type="stl", process=True)  # process: merge duplicated corners
    except (OSError, ValueError) as err:
        raise SpineStudyError(f"cannot read the visual mesh {path}: {err}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise SpineStudyError(f"the visual mesh {path} holds no triangles")
    return mesh


def crease_normals(
    positions: np.ndarray, triangles: np.ndarray, crease_deg: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split vertices at creases: (positions, normals, triangles) of an indexed smooth mesh.

    A corner's normal is the corner-angle-weighted mean of the face normals round
    its vertex that lie within crease_deg of its own face's normal (angle weights,
    so that the thin slivers of CAD exports do not tilt it). Corners of one vertex
    with the same normal share one output vertex.
    """
    corners = positions[triangles]  # (t, 3, 3)
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    length = np.linalg.norm(face, axis=1, keepdims=True)
    keep = length[:, 0] > 2.0 * DEGENERATE_AREA_M2  # slivers have no direction to contribute
    triangles, corners, face = triangles[keep], corners[keep], face[keep] / length[keep]
    edges = [corners[:, (i + 1) % 3] - corners[:, i] for i in range(3)]
    angles = np.stack([_angle(edges[i], -edges[(i + 2) % 3]) for i in range(3)], axis=1)  # (t, 3) at each corner

    vertex = triangles.ravel()  # corner c = 3 * face + k
    order = np.argsort(vertex, kind="stable")
    start = np.searchsorted(vertex[order], np.arange(len(positions) + 1))
    counts = np.diff(start)[vertex]  # corners sharing each corner's vertex
    owner = np.repeat(np.arange(len(vertex)), counts)  # every (corner, neighbour corner) pair
    offsets = np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)
    neighbour = order[start[vertex[owner]] + offsets]
    own_face, other_face = owner // 3, neighbour // 3
    agree = (face[own_face] * face[other_face]).sum(axis=1) >= math.cos(math.radians(crease_deg))
    weighted = face[other_face] * (angles.ravel()[neighbour] * agree)[:, None]
    normals = np.zeros((len(vertex), 3))
    np.add.at(normals, owner, weighted)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)

    key = np.column_stack([vertex, np.round(normals * 1e4).astype(np.int64)])
    unique, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return positions[unique[:, 0]], normals[first], inverse.reshape(-1, 3)


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = (a * b).sum(axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    return np.arccos(np.clip(cos, -1.0, 1.0))


def closed_decimated(mesh: trimesh.Trimesh, keep: float) -> trimesh.Trimesh:
    """A closed mesh (every edge shared by two triangles) decimated to `keep` of its triangles, if it stays
    closed; otherwise, and for an open mesh, the mesh itself.

    Most of ESTER's CAD meshes are open along most of their edges, and quadric
    decimation widens those seams into holes; a closed mesh (the shanks) has no
    seam to widen, and its surface moves by a fraction of a millimetre.
    """
    if keep >= 1.0 or not mesh.is_watertight:
        return mesh
    decimated = mesh.simplify_quadric_decimation(percent=1.0 - keep)
    return decimated if decimated.is_watertight else mesh


def link_mesh(
    visual: Visual,
    material: Material,
    crease_deg: float,
    folder: Path = MESH_DIR,
    keep: float = 1.0,
    closed_keep: float = 1.0,
) -> LinkMesh:
    """One visual in its link frame: its visible triangles wound outwards (render/visibility.py);
    a mirroring scale reverses them so they still face out.

    closed_keep < 1 first decimates a closed mesh to that share (`closed_decimated`):
    the level of detail the renderer draws. keep < 1 decimates any mesh (quadric
    error, fast-simplification through trimesh) to that share of its visible
    triangles: the shadow caster, whose small holes the shadow filter blurs away.
    """
    import trimesh

    mesh = closed_decimated(read_stl(folder / visual.mesh), closed_keep)
    outward = trimesh.Trimesh(mesh.vertices, surveyed_triangles(mesh.vertices, mesh.faces), process=False)
    if keep < 1.0:
        outward = outward.simplify_quadric_decimation(percent=1.0 - keep)
    T = visual_transform(visual)
    positions = np.asarray(outward.vertices, dtype=float) @ T[:3, :3].T + T[:3, 3]
    triangles = np.asarray(outward.faces, dtype=np.int64)
    if np.linalg.det(T[:3, :3]) < 0:
        triangles = triangles[:, ::-1]
    positions, normals, triangles = crease_normals(positions, triangles, crease_deg)
    return LinkMesh(visual.link, positions, normals, triangles, material)


@cache
def robot_meshes(path: Path = VISUALS_FILE, keep: float = 1.0, closed_keep: float = 1.0) -> tuple[LinkMesh, ...]:
    """Every visual mesh of the robot, in the file's order (cached: a renderer builds them once per process);
    keep < 1 and closed_keep < 1 decimate them (see `link_mesh`); the defaults are the shipped meshes."""
    visuals = load_visuals(path)
    return tuple(
        link_mesh(v, visuals.materials[v.material], visuals.crease_deg, path.parent, keep, closed_keep)
        for v in visuals.visuals
    )
