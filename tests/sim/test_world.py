"""The DART world: model loading, torque saturation, limits, locking and contacts."""

import numpy as np
import pytest

from sim.control.model import ACTUATED, SPINE_JOINTS, load_robot
from sim.control.stand import StandController, load_stand_gains
from sim.physics.world import DT_SIM, World
from spinestudy.constants import GRAVITY_MPS2
from spinestudy.errors import SpineStudyError

ROBOT = load_robot()
IN_THE_AIR = [0.0, 0.0, 1.0]


def _index(name: str) -> int:
    return ACTUATED.index(name)


def test_dart_builds_the_22_dof_robot_with_the_model_mass() -> None:
    world = World(ROBOT, IN_THE_AIR, ROBOT.standing_pose())
    assert world.num_dofs == 22
    assert world.mass == pytest.approx(4.182187, abs=1e-5)
    state = world.state()
    np.testing.assert_allclose(state.q, ROBOT.standing_pose())
    np.testing.assert_allclose(state.base_pos, IN_THE_AIR)
    # DART's forward kinematics agrees with the model's
    np.testing.assert_allclose(state.foot_pos, ROBOT.foot_positions(state.base_pose, state.q), atol=1e-9)


def test_torques_saturate_to_the_actuator_table() -> None:
    world = World(ROBOT, IN_THE_AIR, ROBOT.standing_pose())
    applied = world.apply(np.full(16, 100.0))
    np.testing.assert_allclose(applied, ROBOT.effort_limits)
    assert applied[_index("spine_front_pitch")] == 4.32 and applied[_index("fl_roll")] == 2.43
    assert world.apply(np.full(16, -100.0))[_index("rr_knee")] == -4.32


def test_a_saturated_command_moves_the_robot_exactly_like_the_limit_torque() -> None:
    """Saturation happens before DART sees the torque: 50 Nm and 4.32 Nm give the same motion."""
    finals = []
    for command in (50.0, 4.32, 2.0):
        world = World(ROBOT, IN_THE_AIR, np.zeros(16))
        tau = np.zeros(16)
        tau[_index("fl_knee")] = -command
        world.apply(tau)
        world.step(20)
        finals.append(world.state().q[_index("fl_knee")])
    assert finals[0] == pytest.approx(finals[1], abs=1e-12)
    assert finals[0] < finals[2] < 0.0  # and 2 Nm moves it less


def test_velocity_limit_removes_drive_torque_but_not_braking() -> None:
    world = World(ROBOT, IN_THE_AIR, np.zeros(16))
    limit = ROBOT.velocity_limits
    tau = world.saturate(np.full(16, 1.0), np.where(np.arange(16) % 2 == 0, limit, -limit))
    np.testing.assert_allclose(tau[0::2], 0.0)  # pushing further past the limit: cut
    np.testing.assert_allclose(tau[1::2], 1.0)  # pushing back: kept


def test_joint_position_limits_are_enforced() -> None:
    world = World(ROBOT, IN_THE_AIR, np.zeros(16))
    tau = np.zeros(16)
    tau[_index("fl_roll")] = 100.0
    tau[_index("spine_rear_yaw")] = -100.0
    world.apply(tau)
    world.step(200)
    q = world.state().q
    assert q[_index("fl_roll")] == pytest.approx(np.pi / 4, abs=2e-3)
    assert q[_index("spine_rear_yaw")] == pytest.approx(-np.pi / 12, abs=2e-3)


def test_locked_joints_do_not_move_and_take_no_torque() -> None:
    world = World(ROBOT, IN_THE_AIR, np.zeros(16), locked_joints=SPINE_JOINTS)
    applied = world.apply(np.full(16, 1.0))
    np.testing.assert_allclose(applied[:4], 0.0)
    world.step(100)
    np.testing.assert_allclose(world.state().q[:4], 0.0, atol=1e-9)
    with pytest.raises(SpineStudyError, match="cannot lock unknown joints"):
        World(ROBOT, IN_THE_AIR, np.zeros(16), locked_joints=("tail",))


def test_non_finite_torques_are_refused() -> None:
    world = World(ROBOT, IN_THE_AIR, np.zeros(16))
    with pytest.raises(SpineStudyError, match="non-finite"):
        world.apply(np.full(16, np.nan))


def test_a_robot_in_the_air_has_no_contacts() -> None:
    world = World(ROBOT, IN_THE_AIR, ROBOT.standing_pose())
    world.step()
    state = world.state()
    assert not state.contacts.any()
    np.testing.assert_allclose(state.grf, 0.0)
    assert not world.body_on_ground()


def test_a_body_lying_on_the_ground_is_detected() -> None:
    world = World(ROBOT, [0.0, 0.0, 0.05], np.zeros(16), base_rpy=(np.pi / 2, 0.0, 0.0))
    world.step()
    assert world.body_on_ground()


def test_standing_feet_carry_exactly_the_weight_upward() -> None:
    """Sign and size of DART's contact forces: summed vertical GRF = +m·g within 2% standing still."""
    q0 = ROBOT.standing_pose()
    clearance = 0.01
    base_z = -ROBOT.foot_positions(np.eye(4), q0)[:, 2].min() + ROBOT.foot_radius + clearance
    world = World(ROBOT, [0.0, 0.0, base_z], q0)
    controller = StandController(ROBOT, load_stand_gains())
    totals = []
    for _step in range(int(3.0 / (2 * DT_SIM))):
        state = world.state()
        world.apply(controller.torques(state))
        world.step(2)
        if state.t > 2.0:
            assert state.contacts.all()
            totals.append(state.grf.sum(axis=0))
    totals = np.array(totals)
    weight = world.mass * GRAVITY_MPS2
    assert np.all(np.abs(totals[:, 2] - weight) < 0.02 * weight)
    assert np.all(np.abs(totals[:, :2]) < 0.02 * weight)  # and no net push sideways
