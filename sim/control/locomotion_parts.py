"""The parts of the locomotion controller, each with its own state, `reset` and `update`.

As in motion_imitation's `mpc_controller`, the controller is a composition: a
command ramp, a gait clock that says which legs are in stance, a swing part for
the legs in the air, a stance part that solves the MPC for the legs on the ground
and a spine part that follows the strategy. `sim.control.locomotion.LocomotionController`
calls them in that order every control step; each part reads the state and the
outputs of the parts before it, so one part can be tested or replaced alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sim.control.gait import GaitSpec, PhaseClock, contact_schedule_kernel
from sim.control.jit import kernel, plain
from sim.control.kinematics import Kinematics, LegFrames, leg_inverse, stance_torques_kernel
from sim.control.model import ACTUATED, LEGS, SPINE_JOINTS, Leg, RobotModel
from sim.control.mpc import (
    GRAVITY,
    Linearisation,
    MpcParams,
    QpLayout,
    RigidBody,
    StanceMpc,
    com_motion,
    condensed_qp_kernel,
)
from sim.control.reference import CommandedPose, PoseCommand, heading, horizon_reference_kernel, ramp
from sim.control.rotation import cross3_kernel, exp_so3_kernel, matvec3, solve3_into
from sim.control.state import RobotState, StateArrays
from sim.control.strategies import SpineCommand, Strategy
from sim.control.swing import BaseVelocity, FootholdPlan, SwingParams, bezier, bezier_kernel, plan_footholds_kernel

SPINE = np.array([ACTUATED.index(name) for name in SPINE_JOINTS])  # the spine's columns of a (16,) torque


class CommandRamp:
    """The commands after their ramps, and the commanded pose they integrate to (kept on a leash)."""

    def __init__(
        self,
        target_vx: float,
        target_wz: float,
        accel_mps2: float,
        yaw_accel_radps2: float,
        leash_m: float,
        leash_rad: float,
    ) -> None:
        self.target_vx, self.target_wz = float(target_vx), float(target_wz)
        self._accel, self._yaw_accel = accel_mps2, yaw_accel_radps2
        self._leash_m, self._leash_rad = leash_m, leash_rad
        self.reset()

    def reset(self) -> None:
        """From rest; the commanded pose starts where the base is at the first update."""
        self.vx = self.wz = 0.0
        self.yaw = 0.0
        self._pose: CommandedPose | None = None

    @property
    def pose(self) -> CommandedPose:
        if self._pose is None:
            raise RuntimeError("the command ramp has not been updated yet")
        return self._pose

    def update(self, state: RobotState, dt: float) -> None:
        self.vx = ramp(self.vx, self.target_vx, self._accel, dt)
        self.wz = ramp(self.wz, self.target_wz, self._yaw_accel, dt)
        self.yaw = heading(state.base_rot)
        if self._pose is None:
            self._pose = CommandedPose(state.base_pos[:2], self.yaw, self._leash_m, self._leash_rad)
        self._pose.advance(self.vx, self.wz, dt, state.base_pos[:2], self.yaw)


@dataclass(frozen=True)
class GaitPhase:
    """Where the gait is at one control step, per leg in LEGS order."""

    phi: float  # the FL reference phase in [0, 1)
    stance: np.ndarray  # (4,) bool: the gait puts the leg on the ground
    lifting: np.ndarray  # (4,) bool: the leg left stance at this step
    progress: np.ndarray  # (4,) share of its swing a swinging leg has done, in [0, 1]
    swing_s: float  # swing duration at the commanded speed
    stance_s: float  # stance duration at the commanded speed

    def swinging(self) -> tuple[Leg, ...]:
        return tuple(leg for leg, on in zip(_LEGS, self.stance.tolist(), strict=True) if not on)


_LEGS = tuple(Leg)  # iterating the enum itself costs a generator per call


class GaitClock:
    """The phase clock and each leg's state in the gait (motion_imitation's gait generator)."""

    def __init__(self, gait: GaitSpec) -> None:
        self.gait = gait
        self._clock = PhaseClock(gait)
        self.reset()

    def reset(self) -> None:
        """Phase 0, every leg in stance (the robot starts standing)."""
        self._clock.phi = 0.0
        self._was_stance = np.ones(4, dtype=bool)

    @property
    def phi(self) -> float:
        return self._clock.phi

    def update(self, dt: float, vx: float) -> GaitPhase:
        phi = self._clock.advance(dt, vx)
        timing = self.gait.timing_at(vx)
        stance, lifting, progress = _legs_in_gait(phi, self.gait.offsets, timing.duty, self._was_stance)
        self._was_stance = stance
        return GaitPhase(phi, stance, lifting, progress, timing.swing_s, timing.stance_s)


@kernel
def _legs_in_gait(
    phi: float, offsets: tuple[float, float, float, float], duty: float, was_stance: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """GaitClock.update per leg: in stance, just lifted, and the share of the swing done (gait.leg_phases)."""
    stance, lifting, progress = np.empty(4, np.bool_), np.empty(4, np.bool_), np.empty(4)
    for leg in range(4):
        phase = (phi + offsets[leg]) % 1.0
        stance[leg] = phase < duty
        lifting[leg] = was_stance[leg] and not stance[leg]
        progress[leg] = min(max((phase - duty) / (1.0 - duty), 0.0), 1.0)
    return stance, lifting, progress


class SwingTrack(NamedTuple):
    """What each swing leg tracks this step and carries to the next, per leg (4, ...), written in place."""

    liftoff: np.ndarray  # (4, 3) where the foot left the ground, world
    footholds: np.ndarray  # (4, 3) its planned touchdown point, world
    held: np.ndarray  # (4,) bool: its landed foot is held (at held_target), not on the arc
    held_target: np.ndarray  # (4, 3)
    progress: np.ndarray  # (4,) along the arc, in [0, 1]
    rising: np.ndarray  # (4,) bool: still touching at lift-off, so straight up first
    carried: np.ndarray  # (4, 3) the trunk's velocity at the foot at the last step (carried_t)
    carried_t: np.ndarray  # (4,)
    has_carried: np.ndarray  # (4,) bool: the swing has had a last step


class LegGains(NamedTuple):
    """Each leg's fixed numbers for the swing kernels, per leg (4, ...)."""

    columns: np.ndarray  # (4, 3) the leg's roll, pitch, knee in ACTUATED order
    spine: np.ndarray  # (4,) the spine's columns in ACTUATED order
    geometry: np.ndarray  # (4, 5) Kinematics.ik_geometry
    kp: np.ndarray  # (4, 3, 3) joint stiffness
    kd: np.ndarray  # (4, 3, 3) joint damping
    inertia: np.ndarray  # (4, 3, 3) the leg's joint inertia at mid-swing
    mass_jac: np.ndarray  # (4, 3, 3) its mass Jacobian there, hip axes
    lift_1: float  # the Bezier arc's raise of control points 1 and 2, m
    lift_2: float
    feed_forward: bool  # the arc's velocity and the leg's inertia fed forward (False: the original code's PD)


class SwingLegs:
    """The legs in the air: a Bezier arc from lift-off to a Raibert foothold, tracked by an inertia-shaped
    joint PD through inverse kinematics, plus the torque that carries the leg's inertia along with the
    accelerating trunk; a foot that lands early is held where it landed, rolling on, not spinning in place."""

    def __init__(
        self,
        model: RobotModel,
        kin: Kinematics,
        neutral_feet: np.ndarray,
        hips: np.ndarray,
        swing: SwingParams,
        natural_frequency_radps: float,
        damping_ratio: float,
        touchdown_progress: float,
        original_gains: tuple[float, float] | None = None,
    ) -> None:
        """`original_gains` (stiffness, damping), the same on every joint, replace the inertia-shaped PD and
        turn off both feed-forwards: the original code's swing PD."""
        self.kin = kin
        self.neutral_feet = neutral_feet
        self._swing = swing
        self._touchdown_progress = touchdown_progress
        self._radius = model.foot_radius
        kp, kd, inertia, mass_jac = (
            np.array(per_leg) for per_leg in self._gains(model, hips, natural_frequency_radps, damping_ratio)
        )
        if original_gains is not None:
            kp, kd = (np.broadcast_to(gain * np.eye(3), (4, 3, 3)).copy() for gain in original_gains)
        columns = np.array([kin.leg_columns(leg) for leg in Leg])
        lift_1, lift_2 = swing.lift_m
        feed_forward = original_gains is None
        self._leg_gains = plain(
            LegGains(columns, SPINE, kin.ik_geometry, kp, kd, inertia, mass_jac, lift_1, lift_2, feed_forward)
        )
        self.reset()

    def reset(self) -> None:
        self._track = SwingTrack(
            liftoff=np.zeros((4, 3)),
            footholds=np.zeros((4, 3)),
            held=np.zeros(4, dtype=bool),
            held_target=np.zeros((4, 3)),
            progress=np.zeros(4),
            rising=np.zeros(4, dtype=bool),
            carried=np.zeros((4, 3)),
            carried_t=np.zeros(4),
            has_carried=np.zeros(4, dtype=bool),
        )
        self._track_args = plain(self._track)  # the same arrays, for the kernel
        self._landed: list[np.ndarray | None] = [None] * 4  # the centre of an early-touching swing foot, held
        self._landed_t = np.zeros(4)  # when that centre was last rolled on

    @property
    def footholds(self) -> np.ndarray:
        """(4, 3) world touchdown points of the swing legs."""
        return self._track.footholds

    def update(self, state: RobotState, feet: np.ndarray, phase: GaitPhase, vx: float, wz: float, yaw: float) -> None:
        """Record the lift-off points of the legs that just left the ground and plan every swing leg's
        foothold: the hip's neutral foothold where the hip will be at touchdown, plus the Raibert offset."""
        track = self._track
        for leg, lifted in enumerate(phase.lifting.tolist()):
            if lifted:
                track.liftoff[leg] = feet[leg]
                self._landed[leg] = None
                track.has_carried[leg] = False
        _plan_swing(
            track.footholds,
            track.liftoff,
            phase.stance,
            phase.progress,
            phase.swing_s,
            self.neutral_feet,
            plain(BaseVelocity(state.base_pos, state.base_vel, float(state.base_omega[2]))),
            plain(self._swing.foothold_plan(yaw, vx, wz, phase.stance_s)),
        )

    def torques_into(self, state: RobotState, phase: GaitPhase, frames: LegFrames, tau: np.ndarray) -> None:
        """The (3,) roll, pitch, knee torques of every swinging leg, written into their columns of `tau` (16,),
        in one kernel call; `frames` as Kinematics.evaluate gives them."""
        legs = phase.swinging()
        progress = phase.progress.tolist()
        for leg in legs:
            self._prepare(state, leg, frames.feet[leg], progress[leg])
        _swing_legs(
            np.array(legs, dtype=np.int64),
            self._track_args,
            self._leg_gains,
            plain(frames),
            state.arrays,
            phase.swing_s,
            tau,
        )

    def _prepare(self, state: RobotState, leg: Leg, foot: np.ndarray, progress: float) -> None:
        """What the leg tracks this step: its landed foot, held, or the arc (straight up while it still touches)."""
        track = self._track
        late = progress >= self._touchdown_progress
        touching = bool(state.contacts[leg])
        landed = self._landed[leg]
        if late and touching and landed is None:
            landed = self._landed[leg] = foot.copy()  # landed early: hold it there, do not drag it along the arc
            self._landed_t[leg] = state.t
        track.held[leg] = landed is not None
        if landed is not None:
            track.held_target[leg] = self._rolled(state, leg, landed)
        track.progress[leg] = min(max(float(progress), 0.0), 1.0)
        track.rising[leg] = touching and not late

    def _rolled(self, state: RobotState, leg: Leg, landed: np.ndarray) -> np.ndarray:
        """Where a landed foot's centre is held: where it landed, moved on as a sphere rolling on the ground would
        be, by ω × r ẑ per second. Held at the landing point, the centre stays while the leg pivots over it, the
        sphere spins in place and its contact point slides at ω r (75 mm/s at the 5 rad/s of a rear shank).
        Only the position rolls: the velocity target stays the still centre, whose damping brakes the landing
        foot (ω then still holds the swing's own rotation, which taken as rolling would keep the foot moving)."""
        axes = self.kin.rotation_axes(state.base_pose, state.q, leg)
        omega = state.base_omega + axes @ state.dq
        centre: np.ndarray = landed + self._radius * cross3_kernel(omega, _UP) * (state.t - self._landed_t[leg])
        self._landed[leg], self._landed_t[leg] = centre, state.t
        return centre

    def _gains(
        self, model: RobotModel, hips: np.ndarray, wn: float, zeta: float
    ) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
        """Per leg, the 3x3 stiffness and damping wn² M0 and 2 zeta wn M0, M0 the leg's inertia at mid-swing
        (the neutral foothold raised by the arc's peak lift; the inertia hardly changes over a swing), M0 itself
        and the leg's mass Jacobian G = Σ m Jv there, in hip axes."""
        peak = bezier(np.zeros(3), np.zeros(3), 0.41, self._swing)[0][2]
        kp, kd, inertias, mass_jacs = [], [], [], []
        for leg in Leg:
            foot = self.neutral_feet[leg] + np.array([0.0, 0.0, peak])
            q = model.standing_pose()
            q[self.kin.leg_columns(leg)] = self.kin.inverse(leg, hips[leg][:3, :3].T @ (foot - hips[leg][:3, 3]))[0]
            joints = tuple(f"{LEGS[leg]}_{j}" for j in ("roll", "pitch", "knee"))
            inertia = model.joint_inertia(q, joints)
            kp.append(wn * wn * inertia)
            kd.append(2.0 * zeta * wn * inertia)
            inertias.append(inertia)
            mass_jacs.append(hips[leg][:3, :3].T @ model.mass_jacobian(q, joints))
        return kp, kd, inertias, mass_jacs


_UP = np.array([0.0, 0.0, 1.0])  # the ground's normal


@kernel
def _plan_swing(
    footholds: np.ndarray,
    liftoff: np.ndarray,
    stance: np.ndarray,
    progress: np.ndarray,
    swing_s: float,
    neutral: np.ndarray,
    base: BaseVelocity,
    plan: FootholdPlan,
) -> None:
    """sim.control.swing.plan_footholds_kernel for the legs out of `stance`, each `(1 - progress) swing_s` from
    touchdown."""
    base, plan = BaseVelocity(*base), FootholdPlan(*plan)
    swinging, remaining_s = np.empty(4, dtype=np.bool_), np.empty(4)
    for leg in range(4):
        swinging[leg] = not stance[leg]
        remaining_s[leg] = (1.0 - progress[leg]) * swing_s
    plan_footholds_kernel(footholds, swinging, remaining_s, liftoff, neutral, base, plan)


@kernel
def _carried_at(point: np.ndarray, jac: np.ndarray, state: StateArrays, spine: np.ndarray) -> np.ndarray:
    """The velocity the moving base and spine give a leg's `point` (world): v + ω × r + J_spine dq_spine."""
    carried: np.ndarray = state.vel + cross3_kernel(state.omega, point - state.pos)
    dq = state.dq
    for i in range(3):
        moved = 0.0
        for j in spine:
            moved += jac[i, j] * dq[j]
        carried[i] += moved
    return carried


@kernel
def _inertial(
    leg: int,
    frames: LegFrames,
    leg_jac: np.ndarray,
    state: StateArrays,
    gains: LegGains,
    last_carried: np.ndarray,
    since_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The torque that keeps a swing foot on its path while the trunk under the hip accelerates by `a` at the foot
    (the velocity the trunk gives the foot, differenced over the last control step): M0 q̈ for the joint
    acceleration J⁻¹(-a) that cancels it, plus Gᵀ a for carrying the leg's links along, G = Σ m Jv.
    For a point mass at the foot the two cancel; the leg's mass sits near the hip, so they do not.
    Returns the trunk's velocity at the foot now and the torque for its change since `last_carried`, `since_s`
    ago (zero torque if since_s <= 0), with numpy's rounding."""
    carried = _carried_at(frames.feet[leg], frames.jac[leg], state, gains.spine)
    if since_s <= 0.0:
        return carried, np.zeros(3)
    accel = (carried - last_carried) / since_s
    hip_accel = matvec3(frames.hips[leg][:3, :3].T, accel)  # the mass Jacobian is in hip axes
    joint_accel = np.zeros(3)  # a straight (singular) leg gets no feed-forward
    solve3_into(leg_jac, accel, joint_accel)
    return carried, gains.mass_jac[leg].T @ hip_accel - gains.inertia[leg] @ joint_accel


@kernel
def _track(
    leg: int,
    target: np.ndarray,
    d_target: np.ndarray,
    swing_s: float,
    frames: LegFrames,
    leg_jac: np.ndarray,
    state: StateArrays,
    gains: LegGains,
) -> np.ndarray:
    """The swing leg's PD toward the IK of `target` (world), with the joint velocity that moves the foot at
    `d_target` / `swing_s` relative to the base and the spine, both moving."""
    hip, cols, q, dq = frames.hips[leg], gains.columns[leg], state.q, state.dq
    q_des = np.empty(3)
    leg_inverse(matvec3(hip[:3, :3].T, target - hip[:3, 3]), gains.geometry[leg], q_des)
    dq_des = np.zeros(3)  # a straight leg (singular Jacobian): no feed-forward velocity
    if gains.feed_forward:
        carried = _carried_at(target, frames.jac[leg], state, gains.spine)
        solve3_into(leg_jac, d_target / swing_s - carried, dq_des)
    q_err, dq_err = np.empty(3), np.empty(3)
    for k in range(3):
        q_err[k], dq_err[k] = q_des[k] - q[cols[k]], dq_des[k] - dq[cols[k]]
    torque: np.ndarray = gains.kp[leg] @ q_err + gains.kd[leg] @ dq_err  # BLAS, as numpy's @ (matvec3 rounds otherwise)
    return torque


@kernel
def _swing_leg(
    leg: int,
    track: SwingTrack,
    gains: LegGains,
    frames: LegFrames,
    state: StateArrays,
    swing_s: float,
    since_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One swing leg's torques, with numpy's rounding: the target is its held target (standing still) if it is
    held, else the Bezier arc at its progress, straight up from the lift-off point while it is rising; the
    tracking torque (`_track`) plus the inertial feed-forward (`_inertial`), and the trunk's velocity at the foot."""
    jac, cols = frames.jac[leg], gains.columns[leg]
    leg_jac = np.empty((3, 3))  # the leg's own columns of its foot Jacobian
    for i in range(3):
        for k in range(3):
            leg_jac[i, k] = jac[i, cols[k]]
    if gains.feed_forward:
        carried, inertial = _inertial(leg, frames, leg_jac, state, gains, track.carried[leg], since_s)
    else:  # the original code's PD carries nothing along
        carried, inertial = np.zeros(3), np.zeros(3)
    if track.held[leg]:
        target, d_target = track.held_target[leg], np.zeros(3)
    else:
        liftoff = track.liftoff[leg]
        target, d_target = bezier_kernel(liftoff, track.footholds[leg], track.progress[leg], gains.lift_1, gains.lift_2)
        if track.rising[leg]:
            rise = target[2] - liftoff[2]
            target, d_target = liftoff + np.array([0.0, 0.0, rise]), d_target * np.array([0.0, 0.0, 1.0])
    tracking = _track(leg, target, d_target, swing_s, frames, leg_jac, state, gains)
    return tracking + inertial, carried


@kernel
def _swing_legs(
    legs: np.ndarray,
    track: SwingTrack,
    gains: LegGains,
    frames: LegFrames,
    state: StateArrays,
    swing_s: float,
    tau: np.ndarray,
) -> None:
    """`_swing_leg` for each of `legs`, its torques written into its columns of `tau`; the trunk's velocity at
    each foot is kept in the track (at state.t) for the next step."""
    track, gains, frames, state = SwingTrack(*track), LegGains(*gains), LegFrames(*frames), StateArrays(*state)
    t = state.t
    for leg in legs:
        since_s = t - track.carried_t[leg] if track.has_carried[leg] else -1.0
        leg_tau, now = _swing_leg(leg, track, gains, frames, state, swing_s, since_s)
        track.carried[leg], track.carried_t[leg], track.has_carried[leg] = now, t, True
        for k in range(3):
            tau[gains.columns[leg, k]] = leg_tau[k]


class Trunk(NamedTuple):
    """The trunk as the stance MPC plans for it: the rigid body, its COM in the base frame, how the spine turns
    it (spine_inertia_shares, the spine's columns), whether the spine moves, the wanted height and the horizon."""

    body: RigidBody
    com_base: np.ndarray  # (3,)
    shares: np.ndarray  # (4, 3)
    spine: np.ndarray  # (4,)
    spine_free: bool
    height_m: float
    horizon: int  # steps


class StanceForces:
    """The legs on the ground: the RF-MPC's ground forces on the stance feet over the horizon."""

    def __init__(
        self,
        gait: GaitSpec,
        params: MpcParams,
        body: RigidBody,
        com_base: np.ndarray,
        spine_shares: np.ndarray,
        height_m: float,
        spine_free: bool,
    ) -> None:
        self.gait = gait
        self.params = params
        self.body = body
        self.mpc = StanceMpc(params, body)
        self._trunk = plain(Trunk(plain(body), com_base, spine_shares, SPINE, spine_free, height_m, params.horizon))
        self.reset()

    def reset(self) -> None:
        """The weight shared over the four feet: the first solve's linearisation point."""
        self.forces = np.zeros((4, 3))
        self.forces[:, 2] = self.body.mass * -GRAVITY[2] / 4

    def update(
        self, state: RobotState, feet: np.ndarray, footholds: np.ndarray, phi: float, commands: CommandRamp
    ) -> np.ndarray:
        """(4, 3) world forces of the ground on each foot at this step (a swing leg's is not applied)."""
        mp, mpc = self.params, self.mpc
        timing = self.gait.timing_at(commands.vx)
        schedule = contact_schedule_kernel(phi, self.gait.offsets, timing.cycle_s, timing.duty, mp.horizon, mp.dt_s)
        pattern = mpc.pattern(schedule)
        pose = commands.pose
        hessian, gradient = _stance_qp(
            state.arrays,
            self._trunk,
            schedule,
            feet,
            footholds,
            plain(PoseCommand(pose.xy, pose.yaw, commands.vx, commands.wz)),
            self.forces,
            plain(pattern.layout),
        )
        self.forces = mpc.solve_condensed(hessian, gradient, schedule, pattern)
        return self.forces


@kernel
def _stance_qp(
    state: StateArrays,
    trunk: Trunk,
    schedule: np.ndarray,
    feet: np.ndarray,
    footholds: np.ndarray,
    command: PoseCommand,
    forces_op: np.ndarray,
    layout: QpLayout,
) -> tuple[np.ndarray, np.ndarray]:
    """The stance MPC's condensed QP (sim.control.mpc.StanceMpc.condense) from the state, in one call: the MpcProblem
    StanceForces would build (the body's COM motion, each foot minus the COM, a foot in stance now where it is,
    else its foothold, the trunk's attitude and rate with a free spine, the horizon reference) and its Hessian
    and gradient, with the same arithmetic."""
    state, trunk, command, layout = StateArrays(*state), Trunk(*trunk), PoseCommand(*command), QpLayout(*layout)
    body = RigidBody(*trunk.body)
    rot = state.rot
    com, com_vel, omega_body = com_motion(rot, state.pos, state.vel, state.omega, trunk.com_base)
    feet_rel = np.empty((4, 3))
    for leg in range(4):
        planned = feet[leg] if schedule[0, leg] else footholds[leg]
        for i in range(3):
            feet_rel[leg, i] = planned[i] - com[i]
    if trunk.spine_free:
        # the MPC's body is the whole trunk, not the light centre link between the spine joints:
        # turn the base's attitude and rate by the inertia-weighted spine angles and rates
        rot, omega_body = _trunk_motion(rot, omega_body, trunk.shares, state.q, state.dq, trunk.spine)
    reference = horizon_reference_kernel(command, trunk.height_m, trunk.com_base, rot, trunk.horizon, layout.dt)
    point = Linearisation(rot, com, com_vel, omega_body, feet_rel, forces_op)
    return condensed_qp_kernel(body, point, reference, layout)


@kernel
def _trunk_motion(
    rot: np.ndarray, omega_body: np.ndarray, shares: np.ndarray, q: np.ndarray, dq: np.ndarray, spine: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The trunk's attitude rot · exp_so3(sharesᵀ θ) and body rate omega_body + sharesᵀ θ̇ (θ the spine angles),
    with numpy's (BLAS) products, in one call."""
    return rot @ exp_so3_kernel(shares.T @ q[spine]), omega_body + shares.T @ dq[spine]


class SpineControl:
    """The spine: PD toward the strategy's target, plus the feed-forward torque that carries the stance
    feet's forces through it. Stateless: the strategies are functions of the phase and the feet."""

    def __init__(self, strategy: Strategy, neutral_feet: np.ndarray) -> None:
        self.strategy = strategy
        self.neutral_feet = neutral_feet

    def reset(self) -> None:
        """Nothing to forget."""

    def torques(self, state: RobotState, phi: float, jac: np.ndarray, forces: np.ndarray) -> np.ndarray:
        """(4,) SPINE_JOINTS order."""
        command = self.strategy.command(phi, state, state.feet_in_base(), self.neutral_feet)
        return _spine_torques(plain(command), state.q, state.dq, SPINE, state.contacts, forces, jac)


@kernel
def _spine_torques(
    command: SpineCommand,
    q: np.ndarray,
    dq: np.ndarray,
    spine: np.ndarray,
    contacts: np.ndarray,
    forces: np.ndarray,
    jac: np.ndarray,
) -> np.ndarray:
    """SpineControl.torques: kp (target - θ) - kd θ̇ plus the spine columns of stance_torques over the feet in
    contact."""
    target, kp, kd = SpineCommand(*command)
    carried = stance_torques_kernel(jac, forces, contacts)
    tau = np.empty(len(spine))
    for i in range(len(spine)):
        j = spine[i]
        tau[i] = kp[i] * (target[i] - q[j]) - kd[i] * dq[j] + carried[j]
    return tau
