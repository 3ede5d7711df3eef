"""Comparison arms: the simulation as corrected (`none`), or with the original study's known biases put back.

`--compat original` (simulate, sweep, search, and the study file's `compat`) reproduces four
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

from sim.model import RobotModel
from spinestudy.errors import SpineStudyError

COMPAT_ARMS = ("none", "original")
ORIGINAL_HEAD_COM_M = (0.023956, -0.002, 32.368)  # the original URDF's head inertial origin
ORIGINAL_TIMING = "original-code"


@dataclass(frozen=True)
class Biases:
    head_com_slip: bool
    cot_from_start: bool
    foot_pitch_from_max_x: bool
    timing: str | None  # the gait timing preset the arm imposes where a gait offers it


_ARMS = {
    "none": Biases(head_com_slip=False, cot_from_start=False, foot_pitch_from_max_x=False, timing=None),
    "original": Biases(head_com_slip=True, cot_from_start=True, foot_pitch_from_max_x=True, timing=ORIGINAL_TIMING),
}


def check_arm(arm: str) -> None:
    if arm not in _ARMS:
        raise SpineStudyError(f"unknown compat arm {arm!r}; valid arms: {', '.join(COMPAT_ARMS)}")


def biases(arm: str) -> Biases:
    check_arm(arm)
    return _ARMS[arm]


def physics_model(model: RobotModel, arm: str) -> RobotModel:
    """The robot DART simulates in this arm; the controller always plans with `model` itself."""
    if not biases(arm).head_com_slip:
        return model
    head = model.links["head"]
    return model.with_link(replace(head, com=np.array(ORIGINAL_HEAD_COM_M)))
