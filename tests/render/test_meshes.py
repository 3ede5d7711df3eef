"""Primitive meshes and the robot's vertex buffer, checked against closed-form geometry."""

import numpy as np

from render.meshes import PART_COLOURS, robot_vertices, shape_triangles, unit_box, unit_cylinder, unit_sphere
from sim.model import Shape, load_robot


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


def test_robot_vertices_tag_every_link_and_colour_by_part() -> None:
    model = load_robot()
    names, vertices = robot_vertices(model)
    assert names == tuple(model.links)
    indices = set(vertices[:, 9].astype(int))
    assert indices == {i for i, n in enumerate(names) if model.links[n].shapes}
    head = vertices[vertices[:, 9] == names.index("head")]
    np.testing.assert_allclose(head[:, 6:9], np.broadcast_to(PART_COLOURS["head"], head[:, 6:9].shape), rtol=1e-6)
    palette = np.array(list(PART_COLOURS.values()), dtype=np.float32)
    assert len(np.unique(vertices[:, 6:9], axis=0)) == len(palette)
    assert np.isin(vertices[:, 6:9], palette).all()
