"""Rendered pixels: the robot is visible, centred while tracked, its links and shadow move with the log."""

import numpy as np
import pytest

from render.camera import CameraSettings, eye_position, look_at, perspective, project
from render.clip import Shot, draw_shot, load_motion, plan_shot
from render.playback import Motion, link_pose_stack
from render.scene import FOG_START_M, GROUND_HALF_SIZE_M, SUN_DIRECTION, SceneRenderer, ground_corners, ground_split
from sim.control.model import ACTUATED, load_robot
from spinestudy.study import RenderSettings
from tests.render.runlogs import STAND_Z, walking_log, write_run_log

WIDTH, HEIGHT = 320, 240
SETTINGS = RenderSettings(width=WIDTH, height=HEIGHT)


@pytest.fixture(scope="module")
def model():
    return load_robot()


@pytest.fixture(scope="module")
def renderer(model):
    scene = SceneRenderer(model, WIDTH, HEIGHT)
    yield scene
    scene.free()


def _draw(renderer, model, base_pos, q=None, target=(0.0, 0.0, STAND_Z)):
    q = model.standing_pose() if q is None else q
    camera = CameraSettings()
    eye = eye_position(camera, np.zeros(3))
    view = look_at(eye, np.asarray(target, dtype=float))
    projection = perspective(camera.fov_deg, WIDTH / HEIGHT, camera.near_m, camera.far_m)
    links = link_pose_stack(model, renderer.link_names, np.asarray(base_pos, dtype=float), np.zeros(3), q)
    return renderer.draw(links, eye, view, projection), projection @ view


def _changed(a: np.ndarray, b: np.ndarray, threshold: int = 30) -> np.ndarray:
    return np.abs(a.astype(int) - b.astype(int)).max(axis=2) > threshold


def _centroid(mask: np.ndarray) -> np.ndarray:
    rows, cols = np.nonzero(mask)
    return np.array([cols.mean(), rows.mean()])


@pytest.fixture(scope="module")
def background(renderer, model):
    frame, _ = _draw(renderer, model, (50.0, -50.0, -5.0))  # the robot far below the ground
    return frame


def test_the_robot_is_drawn_at_the_look_at_point(renderer, model, background) -> None:
    frame, _view_projection = _draw(renderer, model, (0.0, 0.0, STAND_Z))
    assert frame.shape == (HEIGHT, WIDTH, 3) and frame.dtype == np.uint8
    robot = _changed(frame, background)
    assert 0.02 < robot.mean() < 0.3  # a small dog in a wide shot, not an empty or a full frame
    centre = _centroid(robot)
    assert np.linalg.norm(centre - [WIDTH / 2, HEIGHT / 2]) < 0.1 * WIDTH
    trunk = frame[robot].astype(int)
    assert (trunk[:, 0] - trunk[:, 2] > 60).mean() > 0.3  # the orange trunk colour is there


def test_frames_are_reproducible(renderer, model) -> None:
    first, _ = _draw(renderer, model, (0.0, 0.0, STAND_Z))
    second, _ = _draw(renderer, model, (0.0, 0.0, STAND_Z))
    np.testing.assert_array_equal(first, second)


def test_a_leg_moved_in_the_log_moves_on_screen_and_nothing_else_does(model, background, tmp_path) -> None:
    standing = model.standing_pose()
    bent = standing.copy()
    bent[ACTUATED.index("fl_pitch")] += 0.8
    t = np.arange(0.0, 1.0, 0.005)
    q = np.where((t < 0.5)[:, None], standing, bent)  # the front left hip swings halfway through the log
    base_pos = np.tile([0.0, 0.0, STAND_Z], (len(t), 1))
    camera = CameraSettings()
    shot = plan_shot(load_motion(write_run_log(tmp_path / "run", t, base_pos, q)), 10, camera)
    frames = list(draw_shot(model, shot, SETTINGS, camera))
    before, after = frames[0], frames[-1]
    vp = perspective(camera.fov_deg, WIDTH / HEIGHT, camera.near_m, camera.far_m) @ look_at(shot.eye, shot.targets[0])
    moved = _changed(before, after)
    assert moved.sum() > 100
    base = np.eye(4)
    base[2, 3] = STAND_Z
    old_foot = project(vp, model.link_poses(base, standing)["fl_foot"][:3, 3], WIDTH, HEIGHT)
    new_foot = project(vp, model.link_poses(base, bent)["fl_foot"][:3, 3], WIDTH, HEIGHT)
    col, row = project(vp, model.link_poses(base, standing)["rl_foot"][:3, 3], WIDTH, HEIGHT).round().astype(int)
    assert np.linalg.norm(new_foot - old_foot) > 10
    rows, cols = np.nonzero(moved)
    # a margin: the black foot sphere on its own dark shadow may change by less than the threshold
    lo, hi = np.array([cols.min(), rows.min()]) - 6, np.array([cols.max(), rows.max()]) + 6
    assert np.all((lo <= new_foot) & (new_foot <= hi)) and np.all((lo <= old_foot) & (old_foot <= hi))
    rear_foot = (slice(row - 3, row + 4), slice(col - 3, col + 4))
    assert _changed(before, background)[rear_foot].any()  # the rear left foot is in view
    assert not moved[rear_foot].any()  # and stays put


def test_the_shadow_falls_on_the_ground_away_from_the_sun(renderer, model, background) -> None:
    lifted = (0.0, 0.0, 0.6)  # in the air, so the shadow is separate from the body
    frame, vp = _draw(renderer, model, lifted, target=(0.0, 0.0, 0.3))
    empty, _ = _draw(renderer, model, (50.0, -50.0, -5.0), target=(0.0, 0.0, 0.3))
    trunk_centre = np.array([-0.05, 0.0, 0.6 - 0.05])
    shadow_point = trunk_centre - trunk_centre[2] / SUN_DIRECTION[2] * SUN_DIRECTION
    col, row = np.round(project(vp, shadow_point, WIDTH, HEIGHT)).astype(int)
    patch = (slice(row - 2, row + 3), slice(col - 2, col + 3))
    assert frame[patch].mean() < 0.75 * empty[patch].mean()
    beside = project(vp, shadow_point + [0.0, 0.6, 0.0], WIDTH, HEIGHT).round().astype(int)
    np.testing.assert_array_equal(frame[beside[1], beside[0]], empty[beside[1], beside[0]])


def test_the_tracking_camera_keeps_a_walking_robot_centred_and_it_moves_right_to_left(model, tmp_path) -> None:
    camera = CameraSettings()
    shot = plan_shot(load_motion(walking_log(tmp_path / "walk", seconds=3.0)), 10, camera)
    assert shot.frames == 30
    frames = list(draw_shot(model, shot, SETTINGS, camera))
    still = Shot(shot.motion, shot.eye, np.tile(shot.targets[0], (shot.frames, 1)), shot.fov_deg)
    untracked = list(draw_shot(model, still, SETTINGS, camera))

    def without_robot(planned: Shot) -> list[np.ndarray]:
        m = planned.motion
        hidden = Motion(m.t, m.base_pos + [50.0, -50.0, -5.0], m.base_rpy, m.q)
        return list(draw_shot(model, Shot(hidden, planned.eye, planned.targets, planned.fov_deg), SETTINGS, camera))

    empty, empty_still = without_robot(shot), without_robot(still)
    for index in (0, 15, 29):
        centre = _centroid(_changed(frames[index], empty[index]))
        assert np.linalg.norm(centre - [WIDTH / 2, HEIGHT / 2]) < 0.1 * WIDTH, index
    start, end = (_centroid(_changed(untracked[i], empty_still[i])) for i in (0, 29))
    assert end[0] < start[0] - 0.15 * WIDTH  # 0.87 m forward (+x) is far to the left


def test_silhouettes_are_anti_aliased_and_the_background_is_untouched(model, renderer, background) -> None:
    aliased = SceneRenderer(model, WIDTH, HEIGHT, supersample=1)
    try:
        sharp, _ = _draw(aliased, model, (0.0, 0.0, STAND_Z))
    finally:
        aliased.free()
    smooth, _ = _draw(renderer, model, (0.0, 0.0, STAND_Z))
    robot = _changed(sharp, background)
    near = robot.copy()
    for axis in (0, 1):
        for step in (-1, 1):
            near |= np.roll(robot, step, axis=axis)
    silhouette = near & ~robot | robot & ~np.roll(robot, 1, 0) | robot & ~np.roll(robot, -1, 0)
    a, s, b = (x[silhouette].astype(int) for x in (smooth, sharp, background))
    between = (np.abs(a - b).max(axis=1) > 12) & (np.abs(a - s).max(axis=1) > 12)
    assert between.mean() > 0.3  # edge pixels mix robot and background; unfiltered ones are one or the other
    far = ~near
    for _ in range(3):
        far &= np.roll(far, 1, 0) & np.roll(far, -1, 0) & np.roll(far, 1, 1) & np.roll(far, -1, 1)
    assert np.abs(smooth[far].astype(int) - sharp[far].astype(int)).max() <= 1  # no seam round the robot's window


def test_a_panel_is_drawn_as_the_central_crop_of_the_whole_frame(model, tmp_path) -> None:
    camera = CameraSettings()
    shot = plan_shot(load_motion(walking_log(tmp_path / "walk", seconds=0.3)), 10, camera)
    settings = SETTINGS.model_copy(update={"panel_width": 128})
    whole = list(draw_shot(model, shot, settings, camera))
    panel = list(draw_shot(model, shot, settings, camera, panel=True))
    assert panel[0].shape == (HEIGHT, 128, 3)
    for full, cropped in zip(whole, panel, strict=True):
        difference = np.abs(full[:, 96:224].astype(int) - cropped.astype(int))
        assert difference.mean() < 0.5 and (difference > 40).mean() < 0.002  # the robot's window may snap by a pixel


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _area(triangles: np.ndarray) -> np.ndarray:
    """Signed areas (counter-clockwise seen from above is positive) of (3 k, 3) triangle corners."""
    a, b, c = (triangles[i::3, :2] for i in range(3))
    return 0.5 * _cross(b - a, c - a)


def _inside(triangles: np.ndarray, points: np.ndarray) -> np.ndarray:
    """For each (x, y) point, whether a counter-clockwise triangle of the list holds it."""
    a, b, c = (triangles[i::3, None, :2] for i in range(3))
    edges = [_cross(q - p, points[None] - p) for p, q in ((a, b), (b, c), (c, a))]
    return np.any(np.all(np.array(edges) >= 0.0, axis=0), axis=0)


@pytest.mark.parametrize("height", [0.0, 0.15, 0.3])
def test_the_ground_drawn_without_fog_is_all_nearer_than_the_fog_and_the_pieces_tile_the_ground(height) -> None:
    camera = CameraSettings()
    eye = eye_position(camera, np.zeros(3))
    view_projection = perspective(camera.fov_deg, 4 / 3, camera.near_m, camera.far_m) @ look_at(
        eye, np.array([0.0, 0.0, height])
    )
    ground = ground_corners(np.linalg.inv(view_projection), eye)
    near, far = ground_split(ground, eye)
    assert ground is not None and len(near) and len(far)  # these views reach beyond the fog's start
    assert np.all(_area(near) > 0.0) and np.all(_area(far) > 0.0)  # front faces, seen from above
    assert _area(near).sum() + _area(far).sum() == pytest.approx((2.0 * GROUND_HALF_SIZE_M) ** 2)
    rng = np.random.default_rng(3)
    ndc = np.column_stack([rng.uniform(-1.0, 1.0, (2000, 2)), np.ones(2000), np.ones(2000)])
    far_points = ndc @ np.linalg.inv(view_projection).T
    far_points = far_points[:, :3] / far_points[:, 3:]
    seen = eye + (far_points - eye) * (eye[2] / (eye[2] - far_points[:, 2]))[:, None]  # where each pixel's ray lands
    in_near, in_far = _inside(near, seen[:, :2]), _inside(far, seen[:, :2])
    assert np.all(in_near | in_far) and np.mean(in_near & in_far) < 0.01  # only points on the cut are in both
    assert 0.1 < in_near.mean() < 1.0
    assert np.linalg.norm(seen[in_near] - eye, axis=1).max() <= FOG_START_M + 1e-9
