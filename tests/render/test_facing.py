"""The CPU's back-face culling: it drops only triangles that face away, and the frame does not change."""

from dataclasses import replace

import numpy as np
import pytest

from render.camera import CameraSettings, eye_position, look_at, perspective
from render.facing import FLAT_M2, MARGIN_M, facing_direction, facing_point, triangle_planes
from render.meshes import robot_geometry
from render.playback import link_pose_stack
from render.scene import SceneRenderer
from sim.control.model import load_robot
from tests.render.runlogs import STAND_Z


@pytest.fixture(scope="module")
def model():
    return load_robot()


def _world_sides(geometry, link_poses: np.ndarray, point: np.ndarray | None, direction: np.ndarray | None):
    """Each triangle's signed distance to the point (or along the direction), in world coordinates, and
    whether it has a normal (the sphere's pole triangles are slivers)."""
    corners = geometry.indices.reshape(-1, 3)
    links = geometry.vertices[corners[:, 0], 11].astype(int)
    local = geometry.vertices[corners, :3].astype(float)
    poses = link_poses[links]
    world = np.einsum("tij,tcj->tci", poses[:, :3, :3], local) + poses[:, None, :3, 3]
    normal = np.cross(world[:, 1] - world[:, 0], world[:, 2] - world[:, 0])
    length = np.linalg.norm(normal, axis=1)
    normal = normal / np.where(length > 0, length, 1.0)[:, None]
    if point is not None:
        return (normal * (point - world[:, 0])).sum(axis=1), length > 10 * FLAT_M2
    return normal @ direction, length > 10 * FLAT_M2


@pytest.mark.parametrize("look", ["meshes", "boxes"])
def test_kept_triangles_are_those_that_may_face_the_eye_or_the_sun(model, look) -> None:
    geometry = robot_geometry(model, look)
    planes = triangle_planes(geometry)
    rng = np.random.default_rng(3)
    links = link_pose_stack(model, geometry.link_names, np.array([0.2, -0.1, STAND_Z]), rng.normal(0, 0.2, 3),
                            model.standing_pose())  # fmt: skip
    corners = geometry.indices.reshape(-1, 3)
    eye = np.array([1.7, 1.5, 1.2])
    sun = np.array([0.35, 0.55, 1.0]) / np.linalg.norm([0.35, 0.55, 1.0])
    for kept, (side, solid) in (
        (facing_point(planes, links, eye), _world_sides(geometry, links, eye, None)),
        (facing_direction(planes, links, sun), _world_sides(geometry, links, None, sun)),
    ):
        kept_set = {tuple(t) for t in kept.reshape(-1, 3)}
        expected = {tuple(t) for t in corners[(side > 0) & solid]}  # in front: kept
        dropped = {tuple(t) for t in corners[(side < -2 * MARGIN_M) & solid]}  # clearly behind
        assert expected <= kept_set and not (dropped & kept_set)
        assert 0.3 < len(kept_set) / len(corners) < 0.7  # about half face away


def test_a_frame_is_the_same_with_and_without_the_cpus_culling(model) -> None:
    camera = CameraSettings()
    eye = eye_position(camera, np.zeros(3))
    view = look_at(eye, np.array([0.0, 0.0, STAND_Z]))
    projection = perspective(camera.fov_deg, 4 / 3, camera.near_m, camera.far_m)
    renderer = SceneRenderer(model, 160, 120)
    try:
        links = link_pose_stack(model, renderer.link_names, np.array([0.0, 0.0, STAND_Z]), np.zeros(3),
                                model.standing_pose())  # fmt: skip
        culled = renderer.draw(links, eye, view, projection)
        keep_all = np.array([0.0, 0.0, 0.0, 1.0], dtype=np.float32)  # every triangle 1 m in front of any eye
        for name in ("robot_planes", "caster_planes"):
            planes = getattr(renderer, name)
            setattr(renderer, name, replace(planes, planes=np.broadcast_to(keep_all, planes.planes.shape).copy()))
        whole = renderer.draw(links, eye, view, projection)
    finally:
        renderer.free()
    assert (culled == whole).all()
