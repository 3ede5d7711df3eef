"""Primitive meshes, ESTER's visual meshes and the robot's vertex buffer, against closed-form
geometry and the original URDF's numbers (Nickick-ICRS/ESTER @9dc1f30)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest

from render.meshes import (
    SHAPE_MATERIALS,
    robot_geometry,
    shape_triangles,
    unit_box,
    unit_cylinder,
    unit_sphere,
    welded,
)
from render.visibility import CACHE_ENV, surveyed_triangles
from render.visuals import MESH_DIR, closed_decimated, crease_normals, load_visuals, read_stl, robot_meshes
from sim.control.model import Shape, load_robot

if TYPE_CHECKING:
    import trimesh

# triangles per STL file, as counted in the original repository's meshes (ester_description/meshes/)
FILE_TRIANGLES = {
    "spine/spine_center.stl": 1006, "spine/front_spine_pitch.stl": 2066, "spine/rear_spine_pitch.stl": 2063,
    "spine/front_spine_yaw.stl": 2017, "spine/rear_spine_yaw.stl": 1992, "leg/front_hip_aa.stl": 1009,
    "leg/front_hip_fe.stl": 2034, "leg/front_upper_leg.stl": 2033, "leg/front_lower_leg.stl": 1434,
    "leg/rear_hip_fe.stl": 2034, "leg/rear_upper_leg.stl": 2032, "leg/rear_lower_leg.stl": 1368,
    "head/skull.stl": 2065,
}  # fmt: skip
# link-frame bounding boxes (min, max) after scale and visual origin, from ester-robot.json links.*.visual
LINK_BOUNDS = {
    "base": ((-0.07521, -0.0723, -0.09102), (0.07521, 0.07744, 0.01739)),
    "rear_spine_yaw": ((-0.21339, -0.0785, -0.13464), (0.01948, 0.0785, 0.03087)),
    "head": ((-0.0342, -0.05717, 0.0), (0.10234, 0.05717, 0.08891)),
    "fl_hip_mount": ((0.0, -0.026, -0.02213), (0.03877, 0.10916, 0.02213)),
    "fl_hip": ((-0.07602, -0.0259, -0.05352), (0.02878, 0.014, 0.02407)),
    "fr_hip": ((-0.07602, -0.014, -0.05052), (0.02878, 0.0259, 0.02707)),  # mirrored in y, no z offset
    "rl_hip": ((-0.03518, -0.0259, -0.05352), (0.06962, 0.014, 0.02407)),  # mirrored in x
    "rr_thigh": ((-0.0235, -0.041, -0.16144), (0.0235, 0.003, 0.01481)),
    "fr_shank": ((-0.01345, -0.02, -0.11738), (0.01345, 0.005, 0.01338)),
}


def _area(triangles: np.ndarray) -> float:
    a, b, c = triangles[0::3], triangles[1::3], triangles[2::3]
    return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def _outward_and_counter_clockwise(positions: np.ndarray, normals: np.ndarray) -> bool:
    a, b, c = positions[0::3], positions[1::3], positions[2::3]
    face = np.cross(b - a, c - a)
    keep = np.linalg.norm(face, axis=1) > 1e-12  # the sphere's pole triangles are degenerate
    face, normals = face[keep], normals[0::3][keep]
    positions = np.concatenate([a[keep], b[keep], c[keep]])
    normals_all = np.concatenate([normals, normals, normals])
    return bool(np.all((face * normals).sum(axis=1) > 0) and np.all((positions * normals_all).sum(axis=1) > 0))


def test_unit_primitives_are_closed_outward_and_sized() -> None:
    for positions, normals in (unit_box(), unit_cylinder(), unit_sphere()):
        assert positions.shape == normals.shape and len(positions) % 3 == 0
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)
        assert _outward_and_counter_clockwise(positions, normals)
    assert _area(unit_box()[0]) == np.float64(6.0)
    np.testing.assert_allclose(np.linalg.norm(unit_sphere()[0], axis=1), 1.0)
    assert abs(_area(unit_sphere()[0]) - 4 * np.pi) < 0.05 * 4 * np.pi  # polygonal, slightly under


def test_a_box_shape_is_scaled_and_placed_in_its_link_frame() -> None:
    origin = np.eye(4)
    origin[:3, 3] = [0.1, 0.0, -0.05]
    positions, normals = shape_triangles(Shape("box", (0.2, 0.1, 0.04), origin, "trunk"))
    np.testing.assert_allclose(positions.min(axis=0), [0.0, -0.05, -0.07])
    np.testing.assert_allclose(positions.max(axis=0), [0.2, 0.05, -0.03])
    assert abs(_area(positions) - 2 * (0.2 * 0.1 + 0.1 * 0.04 + 0.2 * 0.04)) < 1e-12
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)


def test_a_cylinder_lies_along_local_z() -> None:
    positions, _ = shape_triangles(Shape("cylinder", (0.02, 0.3), np.eye(4), "leg"))
    np.testing.assert_allclose(positions[:, 2].min(), -0.15)
    np.testing.assert_allclose(positions[:, 2].max(), 0.15)
    np.testing.assert_allclose(np.hypot(positions[:, 0], positions[:, 1]).max(), 0.02)


def test_every_shipped_mesh_loads_with_the_original_meshes_triangle_count() -> None:
    assert {p.relative_to(MESH_DIR).as_posix() for p in MESH_DIR.glob("*/*.stl")} == set(FILE_TRIANGLES)
    for name, count in FILE_TRIANGLES.items():
        assert len(read_stl(MESH_DIR / name).faces) == count, name
    assert (MESH_DIR / "LICENSE").read_text().startswith("MIT License")


def test_meshes_sit_in_their_link_frames_with_the_urdfs_bounding_boxes() -> None:
    meshes = {mesh.link: mesh for mesh in robot_meshes()}
    assert len(meshes) == 22  # every link but the four feet
    for link, (low, high) in LINK_BOUNDS.items():
        np.testing.assert_allclose(meshes[link].bounds, [low, high], atol=2e-5, err_msg=link)
    model = load_robot()
    for link, mesh in meshes.items():  # the simulator's boxes are these bounding boxes too
        box = model.links[link].shapes[0]
        centre, size = box.origin[:3, 3], np.asarray(box.size)
        np.testing.assert_allclose(mesh.bounds, [centre - size / 2, centre + size / 2], atol=2e-5, err_msg=link)
    drawn = sum(len(mesh.triangles) for mesh in meshes.values())
    files = sum(FILE_TRIANGLES[v.mesh] for v in load_visuals().visuals)
    assert 0.9 * files < drawn < files  # hidden triangles dropped, thin sheets doubled (render/visibility.py)


def _signed_volume(mesh) -> float:
    corners = mesh.positions[mesh.triangles] - mesh.positions.mean(axis=0)
    return float(np.einsum("ij,ij->", corners[:, 0], np.cross(corners[:, 1], corners[:, 2])) / 6.0)


@pytest.mark.parametrize(("link", "unmirrored"), [("fr_hip", "fl_hip"), ("rl_hip", "rr_hip")])
def test_a_mirrored_mesh_still_faces_outwards(link, unmirrored) -> None:
    meshes = {mesh.link: mesh for mesh in robot_meshes()}
    # counter-clockwise seen from outside like its unmirrored twin; the volume is the same
    assert _signed_volume(meshes[link]) == pytest.approx(_signed_volume(meshes[unmirrored]), rel=0.01)
    assert _signed_volume(meshes[link]) > 0


def test_normals_are_smooth_within_the_crease_angle_and_split_at_a_cube_edge() -> None:
    positions, _normals = unit_box()
    vertices, index = np.unique(positions, axis=0, return_inverse=True)
    out_positions, out_normals, _triangles = crease_normals(vertices, index.reshape(-1, 3), 35.0)
    assert len(out_positions) == 24  # 8 corners x 3 faces: every cube edge is a crease
    np.testing.assert_allclose(np.abs(out_normals).max(axis=1), 1.0)  # each normal is a face's axis
    theta = np.linspace(0, 2 * np.pi, 13)[:-1]  # a 12-sided prism side: 30 degrees between faces
    ring = np.column_stack([np.cos(theta), np.sin(theta)])
    prism = np.vstack([np.column_stack([ring, np.zeros(12)]), np.column_stack([ring, np.ones(12)])])
    side = [[i, (i + 1) % 12, 12 + (i + 1) % 12] for i in range(12)] + [
        [i, 12 + (i + 1) % 12, 12 + i] for i in range(12)
    ]
    out_positions, out_normals, _ = crease_normals(prism, np.array(side), 35.0)
    assert len(out_positions) == 24  # smooth: one vertex per corner
    np.testing.assert_allclose(
        out_normals[:, :2] / np.linalg.norm(out_normals[:, :2], axis=1, keepdims=True), out_positions[:, :2], atol=1e-9
    )


def test_robot_geometry_tags_every_link_and_takes_materials_from_the_visuals_file() -> None:
    model = load_robot()
    materials = load_visuals().materials
    for look in ("meshes", "boxes"):
        geometry = robot_geometry(model, look)
        assert geometry.link_names == tuple(model.links)
        vertices = geometry.vertices
        assert set(vertices[:, 11].astype(int)) == {
            i for i, n in enumerate(geometry.link_names) if model.links[n].shapes
        }
        assert geometry.indices.max() < len(vertices) and len(geometry.indices) % 3 == 0
        head = vertices[vertices[:, 11] == geometry.link_names.index("head")]
        np.testing.assert_allclose(
            head[:, 6:9], np.broadcast_to(materials["head"].colour, head[:, 6:9].shape), rtol=1e-6
        )
        foot = vertices[vertices[:, 11] == geometry.link_names.index("fl_foot")]
        np.testing.assert_allclose(np.linalg.norm(foot[:, :3], axis=1), model.foot_radius, rtol=1e-6)  # the sphere
    boxes, meshes = robot_geometry(model, "boxes"), robot_geometry(model, "meshes")
    sphere = len(unit_sphere()[0]) // 3
    drawn = robot_meshes(closed_keep=load_visuals().closed_share)
    assert boxes.triangles == 2568 and meshes.triangles == sum(len(m.triangles) for m in drawn) + 4 * sphere
    assert meshes.shadow_caster is not None and meshes.shadow_caster.triangles < 0.35 * meshes.triangles
    assert set(SHAPE_MATERIALS.values()) <= set(materials)


def test_the_visibility_survey_drops_hidden_triangles_turns_inward_ones_and_doubles_sheets(
    tmp_path, monkeypatch
) -> None:
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    positions, _ = unit_box()
    vertices, index = np.unique(positions, axis=0, return_inverse=True)
    cube = index.reshape(-1, 3)  # 12 triangles, counter-clockwise seen from outside
    inner = len(vertices) + np.array([[0, 1, 2]])  # a triangle inside the cube
    sheet = len(vertices) + 3 + np.array([[0, 1, 2]])  # a triangle standing free beside it
    points = np.vstack([vertices, [[-0.2, -0.2, 0], [0.2, -0.2, 0], [0, 0.2, 0]], [[2, 0, 0], [3, 0, 0], [2.5, 0, 1]]])
    triangles = np.vstack([cube[:1, ::-1], cube[1:], inner, sheet])  # the first cube triangle wound inwards
    kept = surveyed_triangles(points, triangles)
    assert len(kept) == 11 + 1 + 2  # the cube, outward; not the inner one; the sheet both ways round
    faces = {tuple(np.roll(t, -int(np.argmin(t)))) for t in kept}
    assert all(tuple(np.roll(t, -int(np.argmin(t)))) in faces for t in cube)  # every cube triangle faces out
    assert tuple(np.roll(inner[0], -int(np.argmin(inner[0])))) not in faces
    assert list(tmp_path.glob("visibility/*.npz"))  # cached by the mesh's contents
    np.testing.assert_array_equal(surveyed_triangles(points, triangles), kept)


def _distances_to_surface(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Each point's distance to the nearest triangle of the mesh (brute force: small meshes)."""
    import trimesh

    triangles = np.repeat(mesh.triangles[None], len(points), axis=0).reshape(-1, 3, 3)
    repeated = np.repeat(points, len(mesh.triangles), axis=0)
    nearest = trimesh.triangles.closest_point(triangles, repeated)
    return np.linalg.norm(nearest - repeated, axis=1).reshape(len(points), -1).min(axis=1)


@pytest.mark.parametrize("name", ["leg/front_lower_leg.stl", "leg/rear_lower_leg.stl"])
def test_a_closed_mesh_is_drawn_decimated_still_closed_and_in_place(name) -> None:
    import trimesh

    share = load_visuals().closed_share
    shipped = read_stl(MESH_DIR / name)
    assert shipped.is_watertight  # the shanks are the meshes without seams
    lod = closed_decimated(shipped, share)
    assert lod.is_watertight and len(lod.faces) <= share * len(shipped.faces) + 2  # no edge left open
    np.testing.assert_allclose(lod.bounds, shipped.bounds, atol=0.5)  # millimetres
    samples, _ = trimesh.sample.sample_surface(lod, 200, seed=1)
    assert _distances_to_surface(shipped, np.vstack([lod.vertices, samples])).max() < 0.5  # 0.5 mm: a tenth of a px
    back, _ = trimesh.sample.sample_surface(shipped, 200, seed=2)
    assert _distances_to_surface(lod, back).max() < 0.5
    assert abs(lod.area - shipped.area) < 0.01 * shipped.area


def test_an_open_mesh_is_drawn_as_shipped() -> None:
    shipped = read_stl(MESH_DIR / "head/skull.stl")
    assert not shipped.is_watertight and closed_decimated(shipped, 0.35) is shipped  # decimation would tear it


def test_the_drawn_meshes_are_the_shipped_ones_but_for_the_closed_shanks() -> None:
    shipped = {mesh.link: mesh for mesh in robot_meshes()}
    drawn = {mesh.link: mesh for mesh in robot_meshes(closed_keep=load_visuals().closed_share)}
    assert drawn.keys() == shipped.keys()
    for link, mesh in drawn.items():
        if link.endswith("_shank"):
            assert len(mesh.triangles) < 0.5 * len(shipped[link].triangles)
            np.testing.assert_allclose(mesh.bounds, shipped[link].bounds, atol=5e-4, err_msg=link)  # m
        else:
            np.testing.assert_array_equal(mesh.triangles, shipped[link].triangles)
            np.testing.assert_array_equal(mesh.positions, shipped[link].positions)


def test_welding_keeps_every_corner_and_the_shadow_caster_is_welded() -> None:
    meshes = robot_geometry(load_robot(), "meshes")
    weld = welded(meshes)
    corners = [g.vertices[g.indices][:, [0, 1, 2, 11]] for g in (weld, meshes)]
    np.testing.assert_array_equal(corners[0], corners[1])  # every corner's position and link, in order
    assert len(weld.vertices) < 0.5 * len(meshes.vertices)
    assert np.all(np.diff(np.unique(weld.indices, return_index=True)[1]) > 0)  # in the order of first use
    caster = meshes.shadow_caster
    assert caster is not None and len(np.unique(caster.vertices[:, [0, 1, 2, 11]], axis=0)) == len(caster.vertices)
