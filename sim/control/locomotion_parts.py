"""The parts of the locomotion controller, each with its own state, `reset` and `update`.

As in motion_imitation's `mpc_controller`, the controller is a composition: a
command ramp, a gait clock that says which legs are in stance, a swing part for
the legs in the air, a stance part that solves the MPC for the legs on the ground
and a spine part that follows the strategy. `sim.control.locomotion.LocomotionController`
calls them in that order every control step; each part reads the state and the
outputs of the parts before it, so one part can be tested or replaced alone.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from sim.control.gait import GaitSpec, PhaseClock, contact_schedule_kernel
from sim.control.jit import cross3_kernel, kernel, matvec3
from sim.control.kinematics import Kinematics, leg_inverse, solve3_into, stance_torques_kernel
from sim.control.model import ACTUATED, LEGS, SPINE_JOINTS, Leg, RobotModel
from sim.control.mpc import GRAVITY, MpcParams, RigidBody, StanceMpc, com_motion, condensed_qp_kernel
from sim.control.reference import CommandedPose, heading, horizon_reference_kernel, ramp
from sim.control.rotation import exp_so3_kernel
from sim.control.state import RobotState
from sim.control.strategies import Strategy
from sim.control.swing import SwingParams, bezier, bezier_kernel, plan_footholds_kernel

SPINE = np.array([ACTUATED.index(name) for name in SPINE_JOINTS])  # the spine's columns of a (16,) torque


class CommandRamp:
    """The commands after their ramps, and the commanded pose they integrate to (kept on a leash)."""

    def __init__(
        self, target_vx: float, target_wz: float, accel_mps2: float, yaw_accel_radps2: float, leash_m: float,
        leash_rad: float,
    ) -> None:  # fmt: skip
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


class SwingLegs:
    """The legs in the air: a Bezier arc from lift-off to a Raibert foothold, tracked by an inertia-shaped
    joint PD through inverse kinematics, plus the torque that carries the leg's inertia along with the
    accelerating trunk; a foot that lands early is held where it landed, rolling on, not spinning in place."""

    def __init__(
        self, model: RobotModel, kin: Kinematics, neutral_feet: np.ndarray, hips: np.ndarray, swing: SwingParams,
        natural_frequency_radps: float, damping_ratio: float, touchdown_progress: float,
    ) -> None:  # fmt: skip
        self.kin = kin
        self.neutral_feet = neutral_feet
        self._swing = swing
        self._touchdown_progress = touchdown_progress
        self._radius = model.foot_radius
        # per leg (4, 3, 3), stacked for the kernel that runs every swing leg at once
        self._kp, self._kd, self._inertia, self._mass_jac = (
            np.array(per_leg) for per_leg in self._gains(model, hips, natural_frequency_radps, damping_ratio)
        )
        self._columns = np.array([kin.leg_columns(leg) for leg in Leg])  # (4, 3)
        # what each swing leg tracks this step (written for the legs in the air, then read by the kernel)
        self._held = np.zeros(4, dtype=bool)  # its landed foot is held (at _held_target), not on the arc
        self._held_target = np.zeros((4, 3))
        self._progress = np.zeros(4)  # along the arc, in [0, 1]
        self._rising = np.zeros(4, dtype=bool)  # still touching at lift-off: straight up first
        self.reset()

    def reset(self) -> None:
        self._liftoff = np.zeros((4, 3))
        self._landed: list[np.ndarray | None] = [None] * 4  # the centre of an early-touching swing foot, held
        self._landed_t = np.zeros(4)  # when that centre was last rolled on
        # the trunk's velocity at each swing foot at the last step (_carried_t), if the swing has had one
        self._carried, self._carried_t, self._has_carried = np.zeros((4, 3)), np.zeros(4), np.zeros(4, dtype=bool)
        self.footholds = np.zeros((4, 3))  # world touchdown points of the swing legs

    def update(self, state: RobotState, feet: np.ndarray, phase: GaitPhase, vx: float, wz: float, yaw: float) -> None:
        """Record the lift-off points of the legs that just left the ground and plan every swing leg's
        foothold: the hip's neutral foothold where the hip will be at touchdown, plus the Raibert offset."""
        for leg, lifted in enumerate(phase.lifting.tolist()):
            if lifted:
                self._liftoff[leg] = feet[leg]
                self._landed[leg] = None
                self._has_carried[leg] = False
        swing = self._swing
        _plan_swing(
            self.footholds, phase.stance, phase.progress, phase.swing_s, self._liftoff, self.neutral_feet,
            state.base_pos, state.base_vel, float(state.base_omega[2]), yaw, vx, wz, phase.stance_s,
            swing.raibert_gain_s, swing.clip_m[0], swing.clip_m[1], swing.touchdown_depth_m,
        )  # fmt: skip

    def torques(
        self, state: RobotState, leg: Leg, foot: np.ndarray, hip: np.ndarray, jac: np.ndarray, progress: float,
        swing_s: float,
    ) -> np.ndarray:  # fmt: skip
        """The leg's (3,) roll, pitch, knee torques; `foot`, `hip` (4x4) and `jac` (3, 16) are the leg's, world."""
        feet, hips, jacs = np.zeros((4, 3)), np.zeros((4, 4, 4)), np.zeros((4, 3, jac.shape[1]))
        feet[leg], hips[leg], jacs[leg] = foot, hip, jac
        tau = np.zeros(jac.shape[1])
        self._prepare(state, leg, foot, progress)
        self._run(state, np.array([leg]), feet, hips, jacs, swing_s, tau)
        leg_tau: np.ndarray = tau[self._columns[leg]]
        return leg_tau

    def torques_into(
        self, state: RobotState, phase: GaitPhase, feet: np.ndarray, hips: np.ndarray, jac: np.ndarray, tau: np.ndarray
    ) -> None:
        """`torques` of every swinging leg, written into their columns of `tau` (16,), in one kernel call;
        `feet` (4, 3), `hips` (4, 4, 4) and `jac` (4, 3, 16) as Kinematics.evaluate gives them."""
        legs = phase.swinging()
        progress = phase.progress.tolist()
        for leg in legs:
            self._prepare(state, leg, feet[leg], progress[leg])
        self._run(state, np.array(legs, dtype=np.int64), feet, hips, jac, phase.swing_s, tau)

    def _prepare(self, state: RobotState, leg: Leg, foot: np.ndarray, progress: float) -> None:
        """What the leg tracks this step: its landed foot, held, or the arc (straight up while it still touches)."""
        late = progress >= self._touchdown_progress
        touching = bool(state.contacts[leg])
        landed = self._landed[leg]
        if late and touching and landed is None:
            landed = self._landed[leg] = foot.copy()  # landed early: hold it there, do not drag it along the arc
            self._landed_t[leg] = state.t
        self._held[leg] = landed is not None
        if landed is not None:
            self._held_target[leg] = self._rolled(state, leg, landed)
        self._progress[leg] = min(max(float(progress), 0.0), 1.0)
        self._rising[leg] = touching and not late

    def _run(
        self, state: RobotState, legs: np.ndarray, feet: np.ndarray, hips: np.ndarray, jac: np.ndarray, swing_s: float,
        tau: np.ndarray,
    ) -> None:  # fmt: skip
        h1, h2 = self._swing.lift_m
        _swing_legs(
            legs, self._held, self._held_target, self._liftoff, self.footholds, self._progress, h1, h2, self._rising,
            swing_s, feet, hips, jac, state.base_pos, state.base_vel, state.base_omega, state.q, state.dq,
            self._columns, SPINE, self.kin.ik_geometry, self._kp, self._kd, state.t, self._carried, self._carried_t,
            self._has_carried, self._mass_jac, self._inertia, tau,
        )  # fmt: skip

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
    footholds: np.ndarray, stance: np.ndarray, progress: np.ndarray, swing_s: float, liftoff: np.ndarray,
    neutral: np.ndarray, base_pos: np.ndarray, base_vel: np.ndarray, wz: float, yaw: float, cmd_vx: float,
    cmd_wz: float, stance_s: float, gain_s: float, clip_x: float, clip_y: float, touchdown_depth_m: float,
) -> None:  # fmt: skip
    """sim.control.swing.plan_footholds for the legs out of `stance`, each `(1 - progress) swing_s` from touchdown."""
    swinging, remaining_s = np.empty(4, dtype=np.bool_), np.empty(4)
    for leg in range(4):
        swinging[leg] = not stance[leg]
        remaining_s[leg] = (1.0 - progress[leg]) * swing_s
    plan_footholds_kernel(
        footholds, swinging, remaining_s, liftoff, neutral, base_pos, base_vel, wz, yaw, cmd_vx, cmd_wz, stance_s,
        gain_s, clip_x, clip_y, touchdown_depth_m,
    )  # fmt: skip


@kernel
def _carried_at(
    point: np.ndarray, jac: np.ndarray, base_pos: np.ndarray, base_vel: np.ndarray, base_omega: np.ndarray,
    dq: np.ndarray, spine: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """The velocity the moving base and spine give a leg's `point` (world): v + ω × r + J_spine dq_spine."""
    carried: np.ndarray = base_vel + cross3_kernel(base_omega, point - base_pos)
    for i in range(3):
        moved = 0.0
        for j in spine:
            moved += jac[i, j] * dq[j]
        carried[i] += moved
    return carried


@kernel
def _inertial(
    foot: np.ndarray, hip: np.ndarray, jac: np.ndarray, leg_jac: np.ndarray, base_pos: np.ndarray,
    base_vel: np.ndarray, base_omega: np.ndarray, dq: np.ndarray, spine: np.ndarray, last_carried: np.ndarray,
    since_s: float, mass_jac: np.ndarray, inertia: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The torque that keeps a swing foot on its path while the trunk under the hip accelerates by `a` at the foot
    (the velocity the trunk gives the foot, differenced over the last control step): M0 q̈ for the joint
    acceleration J⁻¹(-a) that cancels it, plus Gᵀ a for carrying the leg's links along, G = Σ m Jv.
    For a point mass at the foot the two cancel; the leg's mass sits near the hip, so they do not.
    Returns the trunk's velocity at the foot now and the torque for its change since `last_carried`, `since_s`
    ago (zero torque if since_s <= 0), with numpy's rounding."""
    carried = _carried_at(foot, jac, base_pos, base_vel, base_omega, dq, spine)
    if since_s <= 0.0:
        return carried, np.zeros(3)
    accel = (carried - last_carried) / since_s
    hip_accel = matvec3(hip[:3, :3].T, accel)  # the mass Jacobian is in hip axes
    joint_accel = np.zeros(3)  # a straight (singular) leg gets no feed-forward
    solve3_into(leg_jac, accel, joint_accel)
    return carried, mass_jac.T @ hip_accel - inertia @ joint_accel


@kernel
def _track(
    target: np.ndarray, d_target: np.ndarray, swing_s: float, hip: np.ndarray, jac: np.ndarray, leg_jac: np.ndarray,
    base_pos: np.ndarray, base_vel: np.ndarray, base_omega: np.ndarray, q: np.ndarray, dq: np.ndarray,
    cols: np.ndarray, spine: np.ndarray, geometry: np.ndarray, kp: np.ndarray, kd: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """SwingLegs.torques from the target on: the leg's PD toward the IK of `target` (world), with the joint
    velocity that moves the foot at `d_target` / `swing_s` relative to the base and the spine, both moving."""
    q_des = np.empty(3)
    leg_inverse(matvec3(hip[:3, :3].T, target - hip[:3, 3]), geometry, q_des)
    carried = _carried_at(target, jac, base_pos, base_vel, base_omega, dq, spine)
    dq_des = np.zeros(3)  # a straight leg (singular Jacobian): no feed-forward velocity
    solve3_into(leg_jac, d_target / swing_s - carried, dq_des)
    q_err, dq_err = np.empty(3), np.empty(3)
    for k in range(3):
        q_err[k], dq_err[k] = q_des[k] - q[cols[k]], dq_des[k] - dq[cols[k]]
    return kp @ q_err + kd @ dq_err  # BLAS, as numpy's @ (matvec3 rounds differently)


@kernel
def _swing_leg(
    held: bool, held_target: np.ndarray, liftoff: np.ndarray, foothold: np.ndarray, s: float, h1: float, h2: float,
    rising: bool, swing_s: float, foot: np.ndarray, hip: np.ndarray, jac: np.ndarray, base_pos: np.ndarray,
    base_vel: np.ndarray, base_omega: np.ndarray, q: np.ndarray, dq: np.ndarray, cols: np.ndarray, spine: np.ndarray,
    geometry: np.ndarray, kp: np.ndarray, kd: np.ndarray, last_carried: np.ndarray, since_s: float,
    mass_jac: np.ndarray, inertia: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """SwingLegs.torques' arithmetic, with numpy's rounding: the target is `held_target` (standing still) if `held`,
    else the Bezier arc at progress `s` (in [0, 1]), straight up from the lift-off point while `rising`; the
    tracking torque (`_track`) plus the inertial feed-forward (`_inertial`), and the trunk's velocity at the foot."""
    leg_jac = np.empty((3, 3))  # the leg's own columns of its foot Jacobian
    for i in range(3):
        for k in range(3):
            leg_jac[i, k] = jac[i, cols[k]]
    carried, inertial = _inertial(
        foot, hip, jac, leg_jac, base_pos, base_vel, base_omega, dq, spine, last_carried, since_s, mass_jac, inertia
    )
    if held:
        target, d_target = held_target, np.zeros(3)
    else:
        target, d_target = bezier_kernel(liftoff, foothold, s, h1, h2)
        if rising:
            rise = target[2] - liftoff[2]
            target, d_target = liftoff + np.array([0.0, 0.0, rise]), d_target * np.array([0.0, 0.0, 1.0])
    tracking = _track(
        target, d_target, swing_s, hip, jac, leg_jac, base_pos, base_vel, base_omega, q, dq, cols, spine, geometry,
        kp, kd,
    )  # fmt: skip
    return tracking + inertial, carried


@kernel
def _swing_legs(
    legs: np.ndarray, held: np.ndarray, held_target: np.ndarray, liftoff: np.ndarray, footholds: np.ndarray,
    progress: np.ndarray, h1: float, h2: float, rising: np.ndarray, swing_s: float, feet: np.ndarray,
    hips: np.ndarray, jac: np.ndarray, base_pos: np.ndarray, base_vel: np.ndarray, base_omega: np.ndarray,
    q: np.ndarray, dq: np.ndarray, columns: np.ndarray, spine: np.ndarray, geometry: np.ndarray, kp: np.ndarray,
    kd: np.ndarray, t: float, carried: np.ndarray, carried_t: np.ndarray, has_carried: np.ndarray,
    mass_jac: np.ndarray, inertia: np.ndarray, tau: np.ndarray,
) -> None:  # fmt: skip
    """`_swing_leg` for each of `legs` (per-leg arrays are (4, ...)), its torques written into its columns of
    `tau`; the trunk's velocity at each foot is kept in `carried` (at time `carried_t`) for the next step."""
    for leg in legs:
        since_s = t - carried_t[leg] if has_carried[leg] else -1.0
        leg_tau, now = _swing_leg(
            held[leg], held_target[leg], liftoff[leg], footholds[leg], progress[leg], h1, h2, rising[leg], swing_s,
            feet[leg], hips[leg], jac[leg], base_pos, base_vel, base_omega, q, dq, columns[leg], spine, geometry[leg],
            kp[leg], kd[leg], carried[leg], since_s, mass_jac[leg], inertia[leg],
        )  # fmt: skip
        carried[leg], carried_t[leg], has_carried[leg] = now, t, True
        for k in range(3):
            tau[columns[leg, k]] = leg_tau[k]


class StanceForces:
    """The legs on the ground: the RF-MPC's ground forces on the stance feet over the horizon."""

    def __init__(
        self, gait: GaitSpec, params: MpcParams, body: RigidBody, com_base: np.ndarray, spine_shares: np.ndarray,
        height_m: float, spine_free: bool,
    ) -> None:  # fmt: skip
        self.gait = gait
        self.params = params
        self.body = body
        self.mpc = StanceMpc(params, body)
        self._com_base = com_base
        self._spine_shares = spine_shares
        self._height_m = height_m
        self._spine_free = spine_free
        self.reset()

    def reset(self) -> None:
        """The weight shared over the four feet: the first solve's linearisation point."""
        self.forces = np.zeros((4, 3))
        self.forces[:, 2] = self.body.mass * -GRAVITY[2] / 4

    def update(
        self, state: RobotState, feet: np.ndarray, footholds: np.ndarray, phi: float, commands: CommandRamp
    ) -> np.ndarray:
        """(4, 3) world forces of the ground on each foot at this step (a swing leg's is not applied)."""
        mp, mpc, body = self.params, self.mpc, self.body
        start = time.thread_time()  # the MPC's build time starts here: the QP's inputs are built in the same call
        timing = self.gait.timing_at(commands.vx)
        schedule = contact_schedule_kernel(phi, self.gait.offsets, timing.cycle_s, timing.duty, mp.horizon, mp.dt_s)
        pattern = mpc.pattern(schedule)
        pose = commands.pose
        hessian, gradient = _stance_qp(
            state.base_rot, state.base_pos, state.base_vel, state.base_omega, self._com_base, schedule, feet,
            footholds, self._spine_free, self._spine_shares, state.q, state.dq, SPINE, pose.xy, pose.yaw, commands.vx,
            commands.wz, self._height_m, mp.horizon, mp.dt_s, body.inertia, body.inertia_inv, body.mass, self.forces,
            pattern.gather, mpc.qx, pattern.qu, pattern.qu_uref,
        )  # fmt: skip
        self.forces = mpc.solve_condensed(hessian, gradient, schedule, pattern, start)
        return self.forces


@kernel
def _stance_qp(
    rot: np.ndarray, base_pos: np.ndarray, base_vel: np.ndarray, base_omega: np.ndarray, com_base: np.ndarray,
    schedule: np.ndarray, feet: np.ndarray, footholds: np.ndarray, spine_free: bool, shares: np.ndarray,
    q: np.ndarray, dq: np.ndarray, spine: np.ndarray, xy: np.ndarray, yaw: float, vx: float, wz: float,
    height_m: float, steps: int, dt: float, inertia: np.ndarray, inertia_inv: np.ndarray, mass: float,
    forces_op: np.ndarray, gather: np.ndarray, qx: np.ndarray, qu: np.ndarray, qu_uref: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The stance MPC's condensed QP (sim.control.mpc.StanceMpc.condense) from the state, in one call: the MpcProblem
    StanceForces would build (the body's COM motion, each foot minus the COM, a foot in stance now where it is,
    else its foothold, the trunk's attitude and rate with a free spine, the horizon reference) and its Hessian
    and gradient, with the same arithmetic."""
    com, com_vel, omega_body = com_motion(rot, base_pos, base_vel, base_omega, com_base)
    feet_rel = np.empty((4, 3))
    for leg in range(4):
        planned = feet[leg] if schedule[0, leg] else footholds[leg]
        for i in range(3):
            feet_rel[leg, i] = planned[i] - com[i]
    if spine_free:
        # the MPC's body is the whole trunk, not the light centre link between the spine joints:
        # turn the base's attitude and rate by the inertia-weighted spine angles and rates
        rot, omega_body = _trunk_motion(rot, omega_body, shares, q, dq, spine)
    reference = horizon_reference_kernel(xy, yaw, vx, wz, height_m, com_base, rot, steps, dt)
    return condensed_qp_kernel(
        inertia, inertia_inv, mass, rot, feet_rel, forces_op, omega_body, com, com_vel, reference, dt, gather, qx, qu,
        qu_uref,
    )  # fmt: skip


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
        return _spine_torques(
            command.target, command.kp, command.kd, state.q, state.dq, SPINE, state.contacts, forces, jac
        )


@kernel
def _spine_torques(
    target: np.ndarray, kp: np.ndarray, kd: np.ndarray, q: np.ndarray, dq: np.ndarray, spine: np.ndarray,
    contacts: np.ndarray, forces: np.ndarray, jac: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """SpineControl.torques: kp (target - θ) - kd θ̇ plus the spine columns of stance_torques over the feet in
    contact."""
    carried = stance_torques_kernel(jac, forces, contacts)
    tau = np.empty(len(spine))
    for i in range(len(spine)):
        j = spine[i]
        tau[i] = kp[i] * (target[i] - q[j]) - kd[i] * dq[j] + carried[j]
    return tau
