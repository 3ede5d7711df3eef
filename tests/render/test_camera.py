"""Camera maths: look-at, projection, tracking-path smoothing, and the camera file."""

import math

import numpy as np
import pytest

from render.camera import (
    MAX_ZOOM_FOV_DEG,
    CameraSettings,
    eye_position,
    filming_camera,
    load_camera,
    look_at,
    panel_projection,
    perspective,
    project,
    smooth_path,
    zoom_fov,
)
from spinestudy.errors import SpineStudyError


def _view_projection(eye, target, fov_deg=30.0, width=640, height=480):
    return perspective(fov_deg, width / height, 0.05, 60.0) @ look_at(eye, target)


def test_the_look_at_point_projects_to_the_image_centre() -> None:
    eye = eye_position(CameraSettings(), np.array([2.0, -1.0, 0.25]))
    np.testing.assert_allclose(eye, [3.68, 0.57, 1.22])
    target = np.array([2.0, -1.0, 0.25])
    np.testing.assert_allclose(project(_view_projection(eye, target), target, 640, 480), [320, 240], atol=1e-9)


def test_forward_motion_appears_right_to_left() -> None:
    eye = eye_position(CameraSettings(), np.zeros(3))
    vp = _view_projection(eye, np.array([0.0, 0.0, 0.2]))
    behind, ahead = project(vp, np.array([-0.3, 0.0, 0.2]), 640, 480), project(vp, np.array([0.3, 0.0, 0.2]), 640, 480)
    assert ahead[0] < 320 < behind[0]


def test_a_point_at_half_the_field_of_view_lands_on_the_top_edge() -> None:
    # camera at the origin looking along +x; a point 1 m ahead and tan(15 deg) m up is at the top edge for 30 deg
    vp = _view_projection(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    row = project(vp, np.array([1.0, 0.0, np.tan(np.radians(15.0))]), 640, 480)[1]
    assert row == pytest.approx(0.0, abs=1e-9)


def test_smoothing_keeps_a_straight_path_and_removes_the_gait_bob() -> None:
    t = np.arange(0.0, 10.0, 0.01)
    line = np.stack([0.3 * t, np.zeros_like(t), 0.22 + 0.01 * np.sin(2 * np.pi * t / 0.5)], axis=1)
    smooth = smooth_path(t, line, 0.5)
    inner = slice(50, -50)
    np.testing.assert_allclose(smooth[inner, 0], line[inner, 0], atol=1e-9)
    np.testing.assert_allclose(smooth[inner, 2], 0.22, atol=3e-4)  # a 0.5 s window spans one 0.5 s bob
    np.testing.assert_array_equal(smooth_path(t, line, 0.0), line)


def test_camera_file_overrides_defaults(tmp_path) -> None:
    path = tmp_path / "camera.toml"
    path.write_text("[camera]\neye_m = [2, 1.5, 1.0]\nfov_deg = 40\n")
    camera = load_camera(path)
    assert camera.eye_m == (2.0, 1.5, 1.0) and camera.fov_deg == 40.0
    assert camera.look_at_offset_m == CameraSettings().look_at_offset_m


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[camera]\nzoom = 2\n", "camera.toml: unknown key 'camera.zoom'"),
        ("[camera]\neye = [1, 2, 3]\n", "unknown key 'camera.eye'"),  # the unit is in the name: eye_m
        ("[camera]\neye_m = [1, 2]\n", "camera.eye_m: needs at least 3 values"),
        ("[camera]\nfov_deg = 200\n", "camera.fov_deg: Input should be less than or equal to 150"),
        ("[camera]\nfov_deg = 'wide'\n", "camera.fov_deg: Input should be a valid number"),
        ("[camera]\nnear_m = 5\nfar_m = 1\n", "camera: camera needs 0 < near_m < far_m"),
        ("[camera\n", "camera file .*camera.toml is not valid TOML"),
    ],
)
def test_bad_camera_files_name_the_problem(tmp_path, text, message) -> None:
    path = tmp_path / "camera.toml"
    path.write_text(text)
    with pytest.raises(SpineStudyError, match=message):
        load_camera(path)


def test_a_missing_camera_file_is_named(tmp_path) -> None:
    with pytest.raises(SpineStudyError, match=r"cannot read camera file .*nope\.toml: No such file"):
        load_camera(tmp_path / "nope.toml")


def test_the_zoom_makes_a_length_seen_at_one_field_of_view_the_target_length() -> None:
    """Offsets from the axis scale with 1 / tan(fov / 2): 100 px at 40 degrees is 200 px where tan halves."""
    times = np.arange(5) / 10.0
    fov = zoom_fov(times, np.array([100.0, 50.0, 200.0, 100.0, 100.0]), 40.0, 200.0, 0.0)
    half = math.tan(math.radians(20.0))
    np.testing.assert_allclose(np.tan(np.radians(fov) / 2), [half / 2, half / 4, half, half / 2, half / 2])
    view = look_at(np.array([0.0, -3.0, 0.5]), np.zeros(3))
    corners = [np.array([-0.2, 0.0, 0.0]), np.array([0.3, 0.1, 0.05])]
    for at, wanted in ((40.0, None), (float(fov[0]), 200.0)):
        camera = CameraSettings(fov_deg=at)
        columns = [project(panel_projection(camera, 640, 480, 0) @ view, c, 640, 480)[0] for c in corners]
        if wanted is None:
            scale = 100.0 / (columns[1] - columns[0])  # the two corners 100 px apart at 40 degrees ...
        else:
            assert (columns[1] - columns[0]) * scale == pytest.approx(wanted)  # ... are 200 px apart zoomed in


def test_the_zoom_follows_the_smoothed_length_and_stops_at_its_widest() -> None:
    times = np.arange(5) / 10.0
    smoothed = zoom_fov(times, np.array([90.0, 110.0, 90.0, 110.0, 100.0]), 40.0, 100.0, 10.0)
    np.testing.assert_allclose(smoothed, 40.0)  # a window wider than the clip: one field of view, the mean's
    assert zoom_fov(times[:1], np.array([1e4]), 40.0, 100.0, 0.0)[0] == MAX_ZOOM_FOV_DEG


def test_the_original_arm_films_with_the_original_fixed_field_of_view_unless_the_file_says() -> None:
    assert CameraSettings().mode == "zoom" and filming_camera(CameraSettings(), "none").mode == "zoom"
    assert filming_camera(CameraSettings(), "original").mode == "original"
    assert filming_camera(CameraSettings(mode="zoom"), "original").mode == "zoom"
