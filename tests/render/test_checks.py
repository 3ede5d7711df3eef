"""Stimulus checks on planned shots, without rendering: in-panel fit, panel timing, run stability."""

import numpy as np
import pytest

from render.camera import CameraSettings, look_at, panel_projection, perspective, project
from render.checks import fit_problem, panel_fit, run_problem, timing_problem
from render.clip import load_motion, plan_shot
from render.framing import link_corners
from render.meshes import robot_geometry
from sim.control.model import load_robot
from sim.runs.runlog import RunMeta, read_run
from spinestudy.study import RenderSettings
from tests.render.runlogs import walking_log

SETTINGS = RenderSettings(width=640, height=480, fps=10, panel_width=256)


@pytest.fixture(scope="module")
def fitting(tmp_path_factory):
    model = load_robot()
    geometry = robot_geometry(model)
    motion = load_motion(walking_log(tmp_path_factory.mktemp("run") / "walk", seconds=3.0))

    def fit(camera: CameraSettings, settings: RenderSettings = SETTINGS):
        shot = plan_shot(motion, 10, camera)
        return panel_fit(model, geometry.link_names, link_corners(geometry), shot, settings, camera)

    return fit, motion


def test_the_default_camera_keeps_the_robot_inside_its_256_px_panel(fitting) -> None:
    fit, _ = fitting
    result = fit(CameraSettings())
    assert result.inside and 5 < result.margin_px < 128
    assert fit_problem(["fixed"], [result]) is None


def test_a_camera_that_loses_the_robot_fails_naming_the_panel_edge_and_time(fitting) -> None:
    fit, _ = fitting
    narrow = fit(CameraSettings(fov_deg=8.0))  # zoomed in: the robot overflows the panel's sides
    assert not narrow.inside and narrow.edge in ("left", "right")
    beside = fit(CameraSettings(look_at_offset_m=(0.0, 0.6, 0.0)))  # looks past the robot
    assert not beside.inside
    message = fit_problem(["foot", "fixed", "stiffness"], [fit(CameraSettings()), beside, fit(CameraSettings())])
    assert message.startswith("the robot in the middle panel (fixed) leaves its panel at t = ")
    assert f"px past the {beside.edge} edge" in message
    behind = fit(CameraSettings(eye_m=(-0.1, 0.0, 0.3), look_at_offset_m=(3.0, 0.0, 0.0)))  # the eye inside the robot
    assert not behind.inside and "behind the camera" in behind.describe()


def test_the_whole_frame_fits_where_a_narrower_panel_does_not(fitting) -> None:
    fit, _ = fitting
    assert fit(CameraSettings(fov_deg=20.0), SETTINGS.model_copy(update={"panel_width": 0})).inside
    assert not fit(CameraSettings(fov_deg=20.0)).inside


def test_panels_of_unequal_length_or_start_are_named(fitting, tmp_path) -> None:
    _, motion = fitting
    shot = plan_shot(motion, 10, CameraSettings())
    short = plan_shot(load_motion(walking_log(tmp_path / "short", seconds=2.5)), 10, CameraSettings())
    assert timing_problem(["a", "b", "c"], [shot, shot, shot]) is None
    message = timing_problem(["a", "b", "c"], [shot, short, shot])
    assert message == (
        "its panels differ in length or start: "
        "a 30 frames from t = 0.000 s, b 25 frames from t = 0.000 s, c 30 frames from t = 0.000 s"
    )


def test_stability_follows_the_run_log_and_names_the_reason(tmp_path) -> None:
    def meta(name: str, **fields: object) -> RunMeta:
        return read_run(walking_log(tmp_path / name, seconds=0.1, **fields)).meta

    assert run_problem(meta("stable", stable=True)) is None
    assert run_problem(meta("slow", stable=False, unstable_reason="mean speed below 85% of the command")) == (
        "is unstable: mean speed below 85% of the command"
    )
    assert run_problem(meta("fell", stable=False, fall_reason="body touched the ground", fall_time=0.4)) == (
        "is unstable: body touched the ground at t = 0.4 s"
    )


def test_a_panel_projection_is_the_central_crop_of_the_frame() -> None:
    camera = CameraSettings()
    view = look_at(np.array([1.68, 1.57, 1.22]), np.array([0.0, 0.0, 0.2]))
    full = perspective(camera.fov_deg, 640 / 480, camera.near_m, camera.far_m) @ view
    for width in (256, 255, 640):
        panel = panel_projection(camera, 640, 480, width) @ view
        for point in ([0.0, 0.0, 0.2], [0.3, -0.2, 0.0], [-0.4, 0.1, 0.5]):
            column, row = project(full, np.array(point), 640, 480)
            np.testing.assert_allclose(
                project(panel, np.array(point), width, 480), [column - (640 - width) // 2, row], atol=1e-9
            )
