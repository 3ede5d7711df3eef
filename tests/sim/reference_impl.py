"""What the sim tests call the controller's kernels through, and numpy references they are checked against.

The product calls the kernels with their NamedTuple arguments from inside the controller; these take the
plain objects a test builds (a CommandedPose, a GaitSpec, an MpcProblem, one swing leg). Each imports its
sim module when called, so a test module that imports one helper does not load the others' modules.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from sim.control.gait import GaitSpec
    from sim.control.kinematics import LegFrames
    from sim.control.locomotion_parts import SwingLegs
    from sim.control.model import Leg
    from sim.control.mpc import MpcProblem, RigidBody
    from sim.control.reference import CommandedPose
    from sim.control.state import RobotState
    from sim.control.swing import SwingParams


def horizon_reference(
    pose: CommandedPose,
    vx: float,
    wz: float,
    height_m: float,
    com_base: np.ndarray,
    rot_now: np.ndarray,
    steps: int,
    dt: float,
) -> np.ndarray:
    """Desired MPC states (steps, 12) along the commanded arc from `pose` (horizon_reference_kernel)."""
    from sim.control.reference import PoseCommand, horizon_reference_kernel

    return horizon_reference_kernel(PoseCommand(pose.xy, pose.yaw, vx, wz), height_m, com_base, rot_now, steps, dt)


def contact_schedule(phi: float, gait: GaitSpec, vx: float, steps: int, dt: float) -> np.ndarray:
    """(steps, 4) bool planned stance over an MPC horizon at the gait's timing for `vx`."""
    from sim.control.gait import contact_schedule_kernel

    timing = gait.timing_at(vx)
    return contact_schedule_kernel(phi, gait.offsets, timing.cycle_s, timing.duty, steps, dt)


def continuous_model(body: RigidBody, problem: MpcProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A_c, B_c, d_c of xdot = A_c x + B_c u + d_c, linearised about the problem's state."""
    from sim.control.mpc import continuous_model_kernel

    return continuous_model_kernel(body, problem.rot, problem.feet_rel, problem.forces_op, problem.omega_body)


def foothold_offset(
    v_xy: Sequence[float], v_cmd_xy: Sequence[float], stance_s: float, params: SwingParams
) -> np.ndarray:
    """The Raibert offset (x, y) in numpy: K (v - v_cmd) + stance_s v_cmd / 2, clipped per axis."""
    v, v_cmd = np.asarray(v_xy, dtype=float), np.asarray(v_cmd_xy, dtype=float)
    clip = np.asarray(params.clip_m, dtype=float)
    offset: np.ndarray = np.clip(params.raibert_gain_s * (v - v_cmd) + 0.5 * stance_s * v_cmd, -clip, clip)
    return offset


def swing_torques(
    swing: SwingLegs, state: RobotState, frames: LegFrames, leg: Leg, progress: float, swing_s: float
) -> np.ndarray:
    """One swing leg's (3,) roll, pitch, knee torques at `progress` of a `swing_s` swing: the controller's
    call with that leg alone in the air."""
    from sim.control.locomotion_parts import GaitPhase

    stance = np.ones(4, dtype=bool)
    stance[leg] = False
    at = np.zeros(4)
    at[leg] = progress
    tau = np.zeros(state.q.shape[0])
    phase = GaitPhase(0.0, stance, np.zeros(4, dtype=bool), at, swing_s, 0.0)
    swing.torques_into(state, phase, frames, tau)
    leg_tau: np.ndarray = tau[swing.kin.leg_columns(leg)]
    return leg_tau
