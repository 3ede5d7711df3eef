"""Stimulus checks: what must hold for a clip before participants may see it.

Pure: run metadata and planned shots in, findings out; nothing is rendered. A
clip passes when its runs are stable (the simulator's criterion, `stable` in
meta.json), its three panels have the same frame count and start time, and the
robot stays inside its panel on every frame, judged by projecting the corners of
every link's bounding box through the panel's camera (a conservative outline:
the robot lies within the hull of its boxes). An attention-check trap's broken
panel is exempt from stability and the in-panel check; its run must have fallen.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from render.camera import CameraSettings
from render.clip import Shot, drawn_width, view_projections
from render.framing import LinkBoxes, outline_extents
from render.playback import link_pose_frames
from sim.control.model import RobotModel
from sim.runs.runlog import RunMeta
from spinestudy.study import RenderSettings

EDGES = ("left", "top", "right", "bottom")
POSITIONS = ("left", "middle", "right")


@dataclass(frozen=True)
class PanelFit:
    """How close the robot came to its panel's edge over a shot; a negative margin means it left."""

    margin_px: float  # the smallest distance of a box corner to the edge (-inf: a corner behind the eye)
    frame: int  # where that happened
    time_s: float
    edge: str

    @property
    def inside(self) -> bool:
        return self.margin_px >= 0.0

    def describe(self) -> str:
        if self.inside:
            return f"inside its panel on every frame (at least {self.margin_px:.0f} px from the edge)"
        if np.isinf(self.margin_px):
            return f"leaves its panel at t = {self.time_s:.2f} s: part of the robot is behind the camera"
        return f"leaves its panel at t = {self.time_s:.2f} s: {-self.margin_px:.1f} px past the {self.edge} edge"


def panel_fit(
    model: RobotModel,
    link_names: tuple[str, ...],
    boxes: LinkBoxes,
    shot: Shot,
    settings: RenderSettings,
    camera: CameraSettings,
    poses: np.ndarray | None = None,
) -> PanelFit:
    """The robot's closest approach to its panel's edges over every frame of the shot
    (`poses`: the shot's `link_pose_frames`, if the caller has them)."""
    width = drawn_width(settings, True)
    poses = link_pose_frames(model, link_names, shot.motion) if poses is None else poses
    extents = outline_extents(view_projections(shot, settings, camera, width), poses, boxes, width, settings.height)
    times = shot.motion.t
    behind = np.isnan(extents[:, 0])
    if behind.any():
        first = int(np.argmax(behind))
        return PanelFit(-np.inf, first, float(times[first]), "")
    left, top, right, bottom = extents.T
    margins = np.stack([left, top, width - right, settings.height - bottom], axis=1)
    frame, edge = divmod(int(np.argmin(margins)), len(EDGES))
    return PanelFit(float(margins[frame, edge]), frame, float(times[frame]), EDGES[edge])


def broken_problem(meta: RunMeta) -> str | None:
    """Why a trap's broken robot (its run, the controller switched off) would not read as broken, or None."""
    if meta.fall_time is not None:
        return None
    return "did not fall: an attention check's broken robot must collapse and lie still"


def run_problem(meta: RunMeta) -> str | None:
    """Why a run may not be shown, or None: unstable by the simulator's criterion (meta.json `stable`)."""
    if meta.stable:
        return None
    reason = meta.unstable_reason or meta.fall_reason or "no reason recorded"
    when = f" at t = {meta.fall_time} s" if meta.fall_time is not None else ""
    return f"is unstable: {reason}{when}"


def timing_problem(strategies: Sequence[str], shots: Sequence[Shot]) -> str | None:
    """Why a triad's panels would not play in step, or None: unequal frame counts or start times."""
    if len({shot.frames for shot in shots}) == 1 and len({round(shot.start_s, 9) for shot in shots}) == 1:
        return None
    panels = ", ".join(
        f"{name} {shot.frames} frames from t = {shot.start_s:.3f} s"
        for name, shot in zip(strategies, shots, strict=True)
    )
    return f"its panels differ in length or start: {panels}"


def fit_problem(strategies: Sequence[str], fits: Sequence[PanelFit], exempt: int | None = None) -> str | None:
    """Why the robot would not be wholly visible, or None; names the first panel it leaves.

    The `exempt` panel (a trap's broken robot, lying where it fell) is not checked.
    """
    for position, (name, fit) in enumerate(zip(strategies, fits, strict=True)):
        if position != exempt and not fit.inside:
            return f"the robot in the {POSITIONS[position]} panel ({name}) {fit.describe()}"
    return None
