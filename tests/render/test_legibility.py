"""The visibility figures against a hand calculation: a pinhole camera beside a robot whose spine bends."""

import math

import numpy as np
import pytest

from render.camera import look_at, perspective
from render.framing import link_corners
from render.legibility import PanelLegibility, chassis_ends, legibility_problem, panel_legibility, peak_to_peak
from render.meshes import robot_geometry
from render.playback import Motion, link_pose_frames
from sim.control.model import ACTUATED, load_robot
from spinestudy.study import RenderSettings

WIDTH, HEIGHT, FOV_DEG, DISTANCE_M = 428, 720, 30.0, 2.0
THETA, PHI = 0.2, 0.15  # rad: front pitch (+theta, then -theta) and rear pitch


@pytest.fixture(scope="module")
def side_view():
    """Three frames of a robot standing at the origin, filmed from 2 m to its right along +y; the front
    pitch at 0, +theta, -theta and the rear pitch at 0, phi, 0."""
    model = load_robot()
    geometry = robot_geometry(model)
    q = np.zeros((3, len(ACTUATED)))
    q[1, ACTUATED.index("spine_front_pitch")], q[2, ACTUATED.index("spine_front_pitch")] = THETA, -THETA
    q[1, ACTUATED.index("spine_rear_pitch")] = PHI
    motion = Motion(np.array([0.0, 0.1, 0.2]), np.zeros((3, 3)), np.zeros((3, 3)), q)
    eye, target = np.array([0.0, -DISTANCE_M, 0.0]), np.zeros(3)
    view_projection = perspective(FOV_DEG, WIDTH / HEIGHT, 0.05, 60.0) @ look_at(eye, target)
    poses = link_pose_frames(model, geometry.link_names, motion)
    straight = link_pose_frames(model, geometry.link_names, motion, spine=False)
    figures = panel_legibility(
        np.stack([view_projection] * 3), poses, straight, motion.t, geometry, link_corners(geometry), WIDTH, HEIGHT
    )
    return model, geometry, poses, figures


def pinhole_column(point: np.ndarray) -> float:
    """Column of a world point seen from (0, -d, 0) looking along +y: x grows to the right, depth is y + d."""
    focal_px = (HEIGHT / 2) / math.tan(math.radians(FOV_DEG) / 2)
    return WIDTH / 2 + focal_px * point[0] / (point[1] + DISTANCE_M)


def test_the_spine_motion_is_the_chord_of_the_bend_over_the_depth(side_view) -> None:
    model, geometry, _, figures = side_view
    focal_px = (HEIGHT / 2) / math.tan(math.radians(FOV_DEG) / 2)
    head, hips = chassis_ends(geometry)
    joints = {joint.name: joint.origin[:3, 3] for joint in model.joints}  # xyz_m in ester.toml
    # the head end at zero spine: the front pitch joint's origin, up the yaw joint, then the point in its link
    pitch_front = joints["spine_front_pitch"]
    head_world = pitch_front + joints["spine_front_yaw"] + head
    pitch_rear = joints["spine_rear_pitch"]
    hips_world = pitch_rear + joints["spine_rear_yaw"] + hips
    # a pitch turns a point about the joint's y axis: it stays at its depth and moves along a chord
    head_arm = np.hypot(*(head_world - pitch_front)[[0, 2]])
    hips_arm = np.hypot(*(hips_world - pitch_rear)[[0, 2]])
    depth_head, depth_hips = head_world[1] + DISTANCE_M, hips_world[1] + DISTANCE_M
    expected_head = focal_px * 2 * head_arm * math.sin(THETA) / depth_head  # +theta to -theta: a 2 theta chord
    expected_hips = focal_px * 2 * hips_arm * math.sin(PHI / 2) / depth_hips  # 0 to phi and back
    assert figures.head_px == pytest.approx(expected_head, rel=1e-9)
    assert figures.hips_px == pytest.approx(expected_hips, rel=1e-9)
    assert 20 < figures.head_px < 40 and 20 < figures.hips_px < 40  # a 0.2 rad bend from 2 m: tens of pixels
    assert figures.spine_peak_s in (0.1, 0.2)


def test_the_robot_length_is_the_width_of_its_boxes_outline(side_view) -> None:
    _, geometry, poses, figures = side_view
    boxes = link_corners(geometry)
    lengths = []
    for frame in poses:
        columns = [
            pinhole_column(frame[link][:3, :3] @ corner + frame[link][:3, 3])
            for link, corners in zip(boxes.links, boxes.corners, strict=True)
            for corner in corners
        ]
        lengths.append(max(columns) - min(columns))
    assert figures.length_px == pytest.approx((min(lengths), float(np.median(lengths)), max(lengths)), rel=1e-9)
    assert figures.shortest_s == pytest.approx([0.0, 0.1, 0.2][int(np.argmin(lengths))])


def test_peak_to_peak_is_the_widest_gap_between_two_displacements() -> None:
    assert peak_to_peak(np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 4.0]])) == 5.0
    assert peak_to_peak(np.zeros((4, 2))) == 0.0


FIGURES = PanelLegibility((150.0, 180.0, 200.0), 3.4, 2.5, 1.5, 6.0)
STRAIGHT = PanelLegibility((190.0, 195.0, 200.0), 1.0, 0.0, 0.0, 0.0)


def test_a_panel_under_the_thresholds_is_named_with_its_time() -> None:
    settings = RenderSettings(min_robot_px=171)
    assert legibility_problem(["fixed", "foot", "fixed"], [STRAIGHT, FIGURES, STRAIGHT], settings, [0, 2]) == (
        "the robot in the middle panel (foot) is 150.0 px long at t = 3.40 s, under [render] min_robot_px = 171"
    )
    spine = RenderSettings(min_spine_px=3.0)
    assert legibility_problem(["fixed", "foot"] + ["fixed"], [STRAIGHT, FIGURES, STRAIGHT], spine, [0, 2]) == (
        "the robot in the middle panel (foot) moves its spine at most 2.5 px (farthest at t = 6.00 s), "
        "under [render] min_spine_px = 3.0"
    )
    assert legibility_problem(["fixed", "foot", "fixed"], [STRAIGHT, FIGURES, STRAIGHT], spine, [0, 2], 1) is None
    assert (
        legibility_problem(["fixed", "foot", "fixed"], [STRAIGHT, FIGURES, STRAIGHT], RenderSettings(), [0, 2]) is None
    )
