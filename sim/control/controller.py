"""The interface between the simulation loop and any controller (stand, locomotion).

The run loop calls `torques` at 200 Hz and holds the result for two 2.5 ms
physics steps; the world saturates it to the actuator limits. `locked_joints`
are held rigid by the world (the fixed-spine strategy locks `SPINE_JOINTS`).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from sim.control.state import RobotState


class Controller(Protocol):
    locked_joints: tuple[str, ...]

    def torques(self, state: RobotState) -> np.ndarray:
        """Commanded joint torques (16,), ACTUATED order, Nm."""
        ...

    def telemetry(self) -> dict[str, float]:
        """Values for the run log after the latest `torques` call: at least cmd_vx, cmd_wz, phase."""
        ...


class LimpController:
    """The controller switched off: zero torque on every joint, so the robot collapses and lies still.

    Only attention-check traps use it (the `limp` gait): a plainly broken robot filmed from a real run.
    """

    locked_joints: tuple[str, ...] = ()

    def torques(self, state: RobotState) -> np.ndarray:
        return np.zeros(len(state.q))

    def telemetry(self) -> dict[str, float]:
        return {"cmd_vx": 0.0, "cmd_wz": 0.0, "phase": 0.0}
