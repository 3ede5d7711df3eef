"""The snapshot of the simulated robot that a controller sees each control step.

World frame unless a name says otherwise; arrays of 16 follow `sim.control.model.ACTUATED`,
arrays of 4 follow `sim.control.model.LEGS`. Built by `sim.physics.world`, so controllers never
touch the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from sim.control.jit import plain


class StateArrays(NamedTuple):
    """The base's motion and the joints' of a RobotState, as the controller's kernels take them."""

    t: float
    rot: np.ndarray  # (3, 3) base frame -> world
    pos: np.ndarray  # (3,)
    vel: np.ndarray  # (3,)
    omega: np.ndarray  # (3,) world
    q: np.ndarray  # (16,)
    dq: np.ndarray  # (16,)


@dataclass(frozen=True)
class RobotState:
    t: float  # s since the start of the run
    base_pos: np.ndarray  # (3,) base (spine_center) frame origin, world
    base_rot: np.ndarray  # (3, 3) base frame -> world
    base_vel: np.ndarray  # (3,) linear velocity of the base origin, world
    base_omega: np.ndarray  # (3,) angular velocity of the base, world
    q: np.ndarray  # (16,) joint angles, rad
    dq: np.ndarray  # (16,) joint velocities, rad/s
    contacts: np.ndarray  # (4,) bool: the foot touches the ground in the collision result
    grf: np.ndarray  # (4, 3) force ON each foot FROM the ground, world, N
    foot_pos: np.ndarray  # (4, 3) foot sphere centres, world

    @cached_property
    def arrays(self) -> StateArrays:
        """Built once per state, as the `plain` tuple the swing legs' and the stance MPC's kernels take."""
        return plain(StateArrays(self.t, self.base_rot, self.base_pos, self.base_vel, self.base_omega, self.q, self.dq))

    @property
    def base_pose(self) -> np.ndarray:
        """Base frame as a world 4x4, the input `RobotModel.link_poses` takes."""
        T = np.eye(4)
        T[:3, :3] = self.base_rot
        T[:3, 3] = self.base_pos
        return T

    def feet_in_base(self) -> np.ndarray:
        """Foot positions (4, 3) in the base frame: what the strategies and the swing planner use."""
        feet: np.ndarray = (self.foot_pos - self.base_pos) @ self.base_rot
        return feet
