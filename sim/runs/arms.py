"""Comparison arms: the simulation as corrected (`none`), or with the original study's known biases put back.

`--arm original` (simulate, sweep, search, and the study file's `arm`) reproduces four
things the original code did that this project fixes, so that each fix's effect on the cost of
transport can be told apart from plain reproduction error (docs/control.md, "The original arm"):

- the head's centre of mass at z = 32.368 m (a mm/m slip in the URDF) in the simulated robot,
  which adds 0.12 kg m² of roll and pitch inertia; the controller's model keeps the real head;
- the CoT averaged over the whole run from t = 0 (standing, the drop, the ramp), not the steady window;
- the foot strategy's pitch target from the largest fore-aft foot position of that end,
  not the mean offset from the neutral footholds;
- the trot's timing from the original code (`original-code` preset: swing ratio 0.52).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sim.control.model import RobotModel
from sim.control.strategies import StrategyOptions
from spinestudy.errors import SpineStudyError

ARMS = ("none", "original")
ORIGINAL_HEAD_COM_M = (0.023956, -0.002, 32.368)  # the original URDF's head inertial origin
ORIGINAL_TIMING = "original-code"


@dataclass(frozen=True)
class Arm:
    """What one arm changes: each field is one of the original's biases, off in `none`."""

    head_com_slip: bool
    cot_from_start: bool
    strategy: StrategyOptions
    timing: str | None  # the gait timing preset the arm imposes where a gait offers it


_ARMS = {
    "none": Arm(head_com_slip=False, cot_from_start=False, strategy=StrategyOptions(), timing=None),
    "original": Arm(
        head_com_slip=True,
        cot_from_start=True,
        strategy=StrategyOptions(foot_pitch_from_max_x=True),
        timing=ORIGINAL_TIMING,
    ),
}


def get_arm(name: str) -> Arm:
    """The named arm; an unknown name is refused with the valid ones."""
    if name not in _ARMS:
        raise SpineStudyError(f"unknown arm {name!r}; valid arms: {', '.join(ARMS)}")
    return _ARMS[name]


def physics_model(model: RobotModel, name: str) -> RobotModel:
    """The robot DART simulates in this arm; the controller always plans with `model` itself."""
    if not get_arm(name).head_com_slip:
        return model
    head = model.links["head"]
    return model.with_link(replace(head, com=np.array(ORIGINAL_HEAD_COM_M)))
