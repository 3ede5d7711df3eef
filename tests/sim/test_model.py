"""The robot description against the original ESTER URDF's numbers (@9dc1f30) and values derived from them."""

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from sim.control.model import ACTUATED, LEGS, SPINE_JOINTS, load_robot, read_robot
from spinestudy.errors import SpineStudyError

ROBOT = load_robot()
ZERO = np.zeros(16)


def _composite(links: list[str], q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, COM and inertia about the COM of a set of links, base frame."""
    poses = ROBOT.link_poses(np.eye(4), q)
    mass = sum(ROBOT.links[n].mass for n in links)
    coms = {n: poses[n][:3, :3] @ ROBOT.links[n].com + poses[n][:3, 3] for n in links}
    com = sum(ROBOT.links[n].mass * coms[n] for n in links) / mass
    inertia = np.zeros((3, 3))
    for n in links:
        R, r = poses[n][:3, :3], coms[n] - com
        inertia += R @ ROBOT.links[n].inertia @ R.T + ROBOT.links[n].mass * (r @ r * np.eye(3) - np.outer(r, r))
    return mass, com, inertia


def test_22_dof_16_actuated_in_contract_order() -> None:
    revolute = [j.name for j in ROBOT.joints if j.kind == "revolute"]
    assert 6 + len(revolute) == 22
    assert sorted(revolute) == sorted(ACTUATED)
    assert ACTUATED[:4] == SPINE_JOINTS
    assert ACTUATED[4:7] == ("fl_roll", "fl_pitch", "fl_knee")
    assert ROBOT.feet == {"fl": "fl_foot", "fr": "fr_foot", "rl": "rl_foot", "rr": "rr_foot"}
    assert ROBOT.root == "base"


def test_joints_come_after_their_parents() -> None:
    placed = {ROBOT.root}
    for joint in ROBOT.joints:
        assert joint.parent in placed
        placed.add(joint.child)
    assert placed == set(ROBOT.links)


def test_masses_match_the_original_urdf() -> None:
    assert ROBOT.total_mass == pytest.approx(4.182187, abs=1e-5)
    assert ROBOT.links["rear_spine_yaw"].mass == pytest.approx(1.384897)
    assert ROBOT.links["fr_hip"].mass == pytest.approx(0.153185)  # the source's left/right asymmetry
    assert ROBOT.links["fl_hip"].mass == pytest.approx(0.139328)
    assert ROBOT.links["head"].mass < 1e-3


def test_head_com_is_inside_its_geometry_not_32_m_up() -> None:
    head = ROBOT.links["head"]
    (box,) = head.shapes
    assert np.all(np.abs(head.com - box.origin[:3, 3]) <= np.array(box.size) / 2)


def test_composite_body_matches_the_mpc_yaml_inertia() -> None:
    """Without feet and head the composite equals mpc.yaml: this checks every COM, inertia and com_rpy."""
    body = [n for n in ROBOT.links if not n.endswith("_foot") and n != "head"]
    mass, com, inertia = _composite(body, ZERO)
    assert mass == pytest.approx(4.142069, abs=1e-5)
    np.testing.assert_allclose(com, [-0.055726, -0.004468, -0.053218], atol=2e-6)
    expected = [
        [0.0744351, -0.0004102, 0.0047781],
        [-0.0004102, 0.1336131, 0.0023535],
        [0.0047781, 0.0023535, 0.123878],
    ]
    np.testing.assert_allclose(inertia, expected, atol=2e-6)


def test_limits_follow_the_actuator_table() -> None:
    pitch = ROBOT.joint("spine_front_pitch")
    assert (pitch.lower, pitch.upper) == (pytest.approx(-math.pi / 12), pytest.approx(math.pi / 12))
    assert (pitch.effort, pitch.velocity, pitch.gear_ratio) == (4.32, 46.875, 16)
    yaw = ROBOT.joint("spine_rear_yaw")
    assert (yaw.effort, yaw.velocity, yaw.gear_ratio) == (2.43, pytest.approx(83.3333333), 9)
    assert (ROBOT.joint("fl_roll").lower, ROBOT.joint("fl_roll").upper) == (
        pytest.approx(-math.pi / 18),
        pytest.approx(math.pi / 4),
    )
    assert (ROBOT.joint("rr_roll").lower, ROBOT.joint("rr_roll").upper) == (
        pytest.approx(-math.pi / 4),
        pytest.approx(math.pi / 18),
    )
    assert ROBOT.joint("rl_pitch").upper == pytest.approx(3 * math.pi / 4)
    assert ROBOT.joint("fr_knee").lower == pytest.approx(-4 * math.pi / 5)
    np.testing.assert_allclose(ROBOT.effort_limits[4:7], [2.43, 4.32, 4.32])
    assert list(ROBOT.gear_ratios) == [16, 9, 16, 9] + [9, 16, 16] * 4


def test_front_roll_axis_is_tilted_45_degrees_in_the_base_frame() -> None:
    poses = ROBOT.link_poses(np.eye(4), ZERO)
    for leg in LEGS:
        axis = poses[f"{leg}_hip"][:3, :3] @ ROBOT.joint(f"{leg}_roll").axis
        expected = [0.7071068, 0, 0.7071068] if leg[0] == "f" else [1, 0, 0]
        np.testing.assert_allclose(axis, expected, atol=1e-7)


def test_joint_positions_at_zero_match_the_original_urdf() -> None:
    poses = ROBOT.link_poses(np.eye(4), ZERO)
    np.testing.assert_allclose(poses["fl_hip"][:3, 3], [0.11438, 0.0638, -0.04097], atol=1e-5)
    np.testing.assert_allclose(poses["rr_thigh"][:3, 3], [-0.12457, -0.07695, -0.01385], atol=1e-5)


def test_feet_at_zero_and_standing_match_the_original_urdf() -> None:
    zero = ROBOT.foot_positions(np.eye(4), ZERO)
    np.testing.assert_allclose(zero[0], [0.11438, 0.10945, -0.26917], atol=1e-5)
    np.testing.assert_allclose(zero[3], [-0.12457, -0.10845, -0.28285], atol=1e-5)
    q = ROBOT.standing_pose()
    assert q[ACTUATED.index("fl_pitch")] == 0.531 and q[ACTUATED.index("rr_knee")] == 1.053
    standing = ROBOT.foot_positions(np.eye(4), q)
    expected = [
        [0.09907, 0.10945, -0.24106],
        [0.09907, -0.10945, -0.24106],
        [-0.16522, 0.10845, -0.24284],
        [-0.16522, -0.10845, -0.24284],
    ]
    np.testing.assert_allclose(standing, expected, atol=1e-5)


def test_link_poses_compose_with_the_base_pose() -> None:
    base = np.eye(4)
    base[:3, 3] = [1.0, 2.0, 0.25]
    base[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # yaw 90 degrees
    feet = ROBOT.foot_positions(base, ROBOT.standing_pose())
    np.testing.assert_allclose(feet[0], [1.0 - 0.10945, 2.0 + 0.09907, 0.25 - 0.24106], atol=1e-5)


def test_link_poses_rejects_a_wrong_joint_vector() -> None:
    with pytest.raises(ValueError, match=r"\(16,\)"):
        ROBOT.link_poses(np.eye(4), np.zeros(12))


def test_feet_are_spheres_and_legs_do_not_collide() -> None:
    for leg in LEGS:
        (foot,) = ROBOT.links[f"{leg}_foot"].shapes
        assert (foot.kind, foot.size, foot.part, foot.collides) == ("sphere", (0.015,), "foot", True)
        assert not any(s.collides for s in ROBOT.links[f"{leg}_shank"].shapes)
    assert ROBOT.foot_radius == 0.015


def test_trunk_geometry_spans_the_reference_bounding_box() -> None:
    """Standing, the trunk boxes span the original URDF's trunk AABB x -0.258..0.152, y ±0.0785."""
    poses = ROBOT.link_poses(np.eye(4), ROBOT.standing_pose())
    corners = []
    for name, link in ROBOT.links.items():
        for shape in link.shapes:
            if shape.part != "trunk":
                continue
            half = np.array(shape.size) / 2
            for sign in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3):
                corners.append((poses[name] @ shape.origin @ np.append(sign * half, 1.0))[:3])
    corners = np.array(corners)
    np.testing.assert_allclose(corners.min(axis=0)[:2], [-0.258, -0.0785], atol=2e-3)
    np.testing.assert_allclose(corners.max(axis=0)[:2], [0.152, 0.0785], atol=2e-3)


def test_urdf_carries_every_link_joint_and_limit() -> None:
    urdf = ET.fromstring(ROBOT.to_urdf())
    assert {link.get("name") for link in urdf.iter("link")} == set(ROBOT.links)
    joints = {j.get("name"): j for j in urdf.findall("joint")}
    assert len(joints) == len(ROBOT.joints)
    knee = joints["rl_knee"]
    assert knee.get("type") == "revolute"
    assert float(knee.find("limit").get("effort")) == 4.32
    assert float(knee.find("limit").get("upper")) == pytest.approx(4 * math.pi / 5)
    mount = joints["fl_hip_mount_weld"]
    assert mount.get("type") == "fixed"
    assert [float(v) for v in mount.find("origin").get("rpy").split()] == pytest.approx([0, -math.pi / 4, 0])
    foot = next(link for link in urdf.iter("link") if link.get("name") == "fr_foot")
    assert float(foot.find("collision/geometry/sphere").get("radius")) == 0.015
    assert urdf.find("link[@name='fl_shank']/collision") is None


def test_a_malformed_description_is_a_clear_error(tmp_path: Path) -> None:
    text = Path("sim/robot/ester.toml").read_text().replace('name = "fl_knee"', 'name = "fl_elbow"')
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(SpineStudyError, match="revolute joints must be exactly"):
        read_robot(tmp_path / "bad.toml")
    text = Path("sim/robot/ester.toml").read_text()
    (tmp_path / "unitless.toml").write_text(text.replace("mass_kg = 0.412971", "mass = 0.412971", 1))
    with pytest.raises(SpineStudyError, match=r"unitless.toml: unknown key 'links.0.mass'"):  # the unit is in the name
        read_robot(tmp_path / "unitless.toml")
    (tmp_path / "typed.toml").write_text(text.replace("gear_ratio = 16", "gear_ratio = 16.0", 1))
    with pytest.raises(SpineStudyError, match=r"joints.\d+.gear_ratio: Input should be a valid integer, got 16.0"):
        read_robot(tmp_path / "typed.toml")
    (tmp_path / "broken.toml").write_text("[robot\n")
    with pytest.raises(SpineStudyError, match="not valid TOML"):
        read_robot(tmp_path / "broken.toml")
    with pytest.raises(SpineStudyError, match="cannot read robot description"):
        read_robot(tmp_path / "missing.toml")
