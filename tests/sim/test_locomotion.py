"""The locomotion controller on hand-made states (no simulator): forces, torques, spine, commands."""

from dataclasses import replace

import numpy as np
import pytest

from sim.control.gait import gait_table, load_gait, parse_gait
from sim.control.kinematics import stance_torques
from sim.control.locomotion import LocomotionController, load_locomotion_params
from sim.control.model import ACTUATED, SPINE_JOINTS, Leg, load_robot
from sim.control.stand import standing_posture
from sim.control.state import RobotState
from sim.control.strategies import load_strategy
from tests.sim.reference_impl import swing_torques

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
    forces = controller.stance.forces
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
    feed_forward = stance_torques(jac, controller.stance.forces)[SPINE]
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


def _swing_torques(controller: LocomotionController, state: RobotState, leg: Leg, progress: float) -> np.ndarray:
    frames = controller.kin.evaluate(state.base_pose, state.q)
    return swing_torques(controller.swing, state, frames, leg, progress, 0.2)


def test_a_swing_leg_carries_its_inertia_with_the_accelerating_trunk() -> None:
    """The inertial feed-forward is linear in the trunk's acceleration at the foot and absent without one."""
    state = replace(_standing(t=0.005), contacts=np.zeros(4, bool))
    extra = []
    for accel in (0.0, 2.0, 4.0):
        controller = _controller("trot", "fixed")
        _swing_torques(controller, replace(state, t=0.0, base_vel=np.array([-accel * 0.005, 0.0, 0.0])), Leg.FL, 0.3)
        extra.append(_swing_torques(controller, state, Leg.FL, 0.3))  # the same second state, so the same PD
    fresh = _swing_torques(_controller("trot", "fixed"), state, Leg.FL, 0.3)  # first swing step: nothing to difference
    np.testing.assert_allclose(extra[0], fresh, atol=1e-12)
    np.testing.assert_allclose(extra[2] - extra[0], 2.0 * (extra[1] - extra[0]), rtol=1e-9)
    assert np.abs(extra[1] - extra[0]).max() > 1e-3  # 2 m/s² on a 0.33 kg leg: a few mNm


def test_a_landed_foot_rolls_instead_of_spinning() -> None:
    """Held after an early touchdown, the foot's centre moves on by ω × r ẑ, as a rolling sphere's would."""
    controller = _controller("trot", "fixed")
    state = _standing()
    _swing_torques(controller, state, Leg.RL, 0.9)  # late in the swing and touching: held where it landed
    landed = controller.swing._landed[Leg.RL].copy()
    dq = np.zeros(16)
    dq[ACTUATED.index("rl_pitch")] = 5.0  # the shank turns about the world +y axis: ω = (0, 5, 0) rad/s
    _swing_torques(controller, replace(state, t=0.01, dq=dq), Leg.RL, 0.92)
    np.testing.assert_allclose(controller.swing._landed[Leg.RL] - landed, [MODEL.foot_radius * 5.0 * 0.01, 0, 0])
