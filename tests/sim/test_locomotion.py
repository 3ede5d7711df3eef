"""The locomotion controller on hand-made states (no simulator): forces, torques, spine, commands."""

import numpy as np
import pytest

from sim.gait import gait_table, load_gait, parse_gait
from sim.kinematics import stance_torques
from sim.locomotion import LocomotionController, load_locomotion_params
from sim.model import ACTUATED, SPINE_JOINTS, load_robot
from sim.stand import standing_posture
from sim.state import RobotState
from sim.strategies import load_strategy

MODEL = load_robot()
SPINE = [ACTUATED.index(j) for j in SPINE_JOINTS]


def _standing(t: float = 0.0) -> RobotState:
    q = standing_posture(MODEL, 0.22)  # feet on the ground under a level base at the commanded height
    feet = MODEL.foot_positions(np.eye(4), q)
    base = np.array([0.0, 0.0, 0.22])
    return RobotState(
        t=t, base_pos=base, base_rot=np.eye(3), base_vel=np.zeros(3), base_omega=np.zeros(3),
        q=q, dq=np.zeros(16), contacts=np.ones(4, bool), grf=np.zeros((4, 3)), foot_pos=feet + base,
    )  # fmt: skip


def _controller(
    gait: str, strategy: str, vx: float = 0.3, wz: float = 0.0, timing: str | None = None
) -> LocomotionController:
    spec = parse_gait(gait, gait_table(gait, timing), "test") if timing else load_gait(gait)
    return LocomotionController(MODEL, spec, vx, wz, load_strategy(strategy, gait), load_locomotion_params())


def test_fixed_spine_is_locked_and_takes_no_torque() -> None:
    controller = _controller("walk", "fixed")
    assert controller.locked_joints == SPINE_JOINTS
    tau = controller.torques(_standing())
    np.testing.assert_array_equal(tau[SPINE], 0.0)


def test_stance_torques_carry_the_weight_through_the_stance_legs() -> None:
    controller = _controller("trot", "fixed", vx=0.0, timing="paper-table")
    state = _standing()
    tau = controller.torques(state)
    forces = controller._forces
    # paper-table trot at rest, phi = 0: all four legs in stance (duty 2/3, FR/RL at phase 0.5); weight carried
    assert forces[:, 2].sum() == pytest.approx(MODEL.total_mass * 9.81, rel=0.1)
    _, _, jac = controller.kin.evaluate(state.base_pose, state.q)
    expected = stance_torques(jac, forces)
    legs = [i for i in range(16) if i not in SPINE]
    np.testing.assert_allclose(tau[legs], expected[legs], atol=1e-9)
    # pushing down on the ground: the knees work against gravity (front knees bend negative, rear positive)
    assert tau[ACTUATED.index("fl_knee")] > 0.2 and tau[ACTUATED.index("rl_knee")] < -0.2


def test_a_free_spine_gets_pd_plus_the_feet_feed_forward() -> None:
    controller = _controller("walk", "stiffness")
    assert controller.locked_joints == ()
    state = _standing()  # spine straight and still: the PD term is kp * (0 - 0) - kd * 0 = 0
    tau = controller.torques(state)
    _, _, jac = controller.kin.evaluate(state.base_pose, state.q)
    feed_forward = stance_torques(jac, controller._forces)[SPINE]
    np.testing.assert_allclose(tau[SPINE], feed_forward, atol=1e-9)
    assert np.abs(feed_forward[[0, 2]]).max() > 0.05  # the pitch joints carry the legs' load


def test_commands_ramp_and_are_reported() -> None:
    controller = _controller("turn", "fixed", vx=0.3, wz=-0.5)
    for k in range(41):  # 0.2 s at 200 Hz
        controller.torques(_standing(t=0.005 * k))
    telemetry = controller.telemetry()
    assert telemetry["cmd_vx"] == pytest.approx(0.1)  # 0.5 m/s^2 x 0.2 s
    assert telemetry["cmd_wz"] == pytest.approx(-0.2)  # 1 rad/s^2 x 0.2 s, ramped down
    assert telemetry["phase"] == pytest.approx(0.2 / 0.4)  # walk cycle 0.4 s
