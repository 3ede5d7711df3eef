"""Electrical power and cost of transport, the paper's motor model.

Each actuated joint is a 270 Kv BLDC motor behind a gearbox of ratio N (16:1 for
pitch and knee, 9:1 for yaw and roll). A joint torque τ needs the motor current
I = τ·Kv/N (Kv in rad/s/V, the inverse of the torque constant), which heats the
winding by I²R; the shaft delivers |τ·q̇|. Efficiency is otherwise ignored, as in
the paper. Pure numpy.
"""

from __future__ import annotations

import math

import numpy as np

from sim.control.model import ACTUATED, SPINE_JOINTS, load_robot
from spinestudy.constants import GRAVITY_MPS2

MOTOR_KV_RPM_PER_V = 270.0
MOTOR_KV_RAD_S_PER_V = MOTOR_KV_RPM_PER_V * 2.0 * math.pi / 60.0  # 28.274
WINDING_RESISTANCE_OHM = 0.27
SPINE_MASK = np.array([name in SPINE_JOINTS for name in ACTUATED])


def joint_power(tau: np.ndarray, dq: np.ndarray, gear_ratios: np.ndarray | None = None) -> np.ndarray:
    """Electrical power (W) per actuated joint: I²R + |τ·q̇| with I = τ·Kv/N.

    tau, dq: (..., 16) in ACTUATED order; gear ratios default to the robot's.
    """
    tau, dq = np.asarray(tau, dtype=float), np.asarray(dq, dtype=float)
    ratios = load_robot().gear_ratios if gear_ratios is None else np.asarray(gear_ratios, dtype=float)
    current = tau * MOTOR_KV_RAD_S_PER_V / ratios
    power: np.ndarray = current**2 * WINDING_RESISTANCE_OHM + np.abs(tau * dq)
    return power


def split_power(power: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(total, spine, legs) summed over the last axis of per-joint power (..., 16)."""
    power = np.asarray(power, dtype=float)
    spine = power[..., SPINE_MASK].sum(axis=-1)
    legs = power[..., ~SPINE_MASK].sum(axis=-1)
    return spine + legs, spine, legs


def cost_of_transport(power: np.ndarray, mass: float, v_cmd: float) -> float | None:
    """Mean power over the samples given (the steady window) / (m·g·v_cmd); None when v_cmd is 0,
    where transport cost is undefined (standing, turning on the spot)."""
    power = np.asarray(power, dtype=float)
    if v_cmd == 0.0 or power.size == 0:
        return None
    return float(power.mean() / (mass * GRAVITY_MPS2 * abs(v_cmd)))


def limit_shares(
    tau: np.ndarray, dq: np.ndarray, effort: np.ndarray, velocity: np.ndarray, tolerance: float = 0.01
) -> tuple[np.ndarray, np.ndarray]:
    """Per joint (16,), the share of physics steps (rows) at the velocity limit and at the torque limit.

    tau, dq: (n, 16). A joint counts as at a limit within `tolerance` (relative) of it: the world
    clips torques exactly, DART clamps velocities exactly.
    """
    tau, dq = np.atleast_2d(tau), np.atleast_2d(dq)
    at_velocity = np.abs(dq) >= (1.0 - tolerance) * np.asarray(velocity)
    at_torque = np.abs(tau) >= (1.0 - tolerance) * np.asarray(effort)
    return at_velocity.mean(axis=0), at_torque.mean(axis=0)
