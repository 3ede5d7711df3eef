"""What a participant can see of the robot and its spine: sizes and motions on screen, from the run and the camera.

Pure numpy; nothing is rendered. Two figures per panel:
- the robot's projected length in px: the width of its outline on screen (the hull of
  its links' bounding boxes, as render/framing.py projects them), min, median and max
  over the clip's frames;
- the spine's visible motion in px: the peak-to-peak image displacement of the head
  end and of the hip end of the chassis that the spine joints cause. Each frame is
  projected twice, with the logged spine angles and with them zeroed (same base pose,
  same legs); the displacement is the difference of the two images of a point, and
  its peak-to-peak the largest distance between two frames' displacements.
The head end is the front face's centre of the front body's visuals (the link the
spine's front yaw joint moves), the hip end the rear face's centre of the rear body's.
A `[render]` threshold (`min_robot_px`, `min_spine_px`) that a clip's panel misses
stops the build; the baseline's panels (its spine is held straight) are exempt from
the spine's, a trap's broken panel from both.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from render.framing import LinkBoxes, outline_extents
from render.meshes import RobotGeometry
from spinestudy.errors import SpineStudyError
from spinestudy.study import RenderSettings

FRONT_BODY, REAR_BODY = "front_spine_yaw", "rear_spine_yaw"  # the chassis' links that the spine joints move
POSITIONS = ("left", "middle", "right")


@dataclass(frozen=True)
class PanelLegibility:
    """A panel's robot length (px) over the clip and the spine's visible motion (px) at its two ends."""

    length_px: tuple[float, float, float]  # min, median, max
    shortest_s: float  # when the robot is shortest
    head_px: float  # peak-to-peak displacement of the head end caused by the spine
    hips_px: float
    spine_peak_s: float  # when the spine moves an end farthest from where a straight chassis puts it

    def to_dict(self) -> dict[str, Any]:
        low, median, high = (round(value, 1) for value in self.length_px)
        return {
            "robot_px": {"min": low, "median": median, "max": high},
            "spine_px": {"head": round(self.head_px, 1), "hips": round(self.hips_px, 1)},
        }

    def describe(self) -> str:
        low, median, high = self.length_px
        return (
            f"robot {low:.0f}-{high:.0f} px long (median {median:.0f}); "
            f"the spine moves its head {self.head_px:.1f} px and its hips {self.hips_px:.1f} px"
        )


def chassis_ends(geometry: RobotGeometry) -> np.ndarray:
    """(2, 3) the head end (in the front body's frame) and the hip end (in the rear body's frame)."""
    try:
        front, rear = geometry.bounds[FRONT_BODY], geometry.bounds[REAR_BODY]
    except KeyError as err:
        raise SpineStudyError(f"the robot has no drawn link {err.args[0]!r} to measure the spine's motion") from None
    head = np.array([front[1][0], *(front.mean(axis=0)[1:])])
    hips = np.array([rear[0][0], *(rear.mean(axis=0)[1:])])
    return np.stack([head, hips])


def image_points(
    view_projections: np.ndarray, poses: np.ndarray, links: Sequence[int], points: np.ndarray, width: int, height: int
) -> np.ndarray:
    """(frames, len(links), 2) pixel (column, row) of each link-frame point through every frame's camera."""
    chosen = poses[:, list(links)]  # (n, p, 4, 4)
    world = np.einsum("npij,pj->npi", chosen[:, :, :3, :3], points) + chosen[:, :, :3, 3]
    clip = np.einsum("nij,npj->npi", view_projections[:, :, :3], world) + view_projections[:, None, :, 3]
    ndc = clip[:, :, :2] / clip[:, :, 3:]
    return np.stack([(ndc[..., 0] + 1.0) / 2.0 * width, (1.0 - ndc[..., 1]) / 2.0 * height], axis=-1)


def peak_to_peak(displacements: np.ndarray) -> float:
    """The largest distance between two of the (n, 2) displacements: the 2-D peak-to-peak."""
    gaps = displacements[:, None, :] - displacements[None, :, :]
    return float(np.sqrt((gaps**2).sum(axis=-1)).max())


def panel_legibility(
    view_projections: np.ndarray,
    poses: np.ndarray,
    straight: np.ndarray,
    times: np.ndarray,
    geometry: RobotGeometry,
    boxes: LinkBoxes,
    width: int,
    height: int,
) -> PanelLegibility:
    """A panel's figures from its frames' view-projections and its link poses (`link_pose_frames`) with the
    logged spine angles (`poses`) and with them zeroed (`straight`)."""
    extents = outline_extents(view_projections, poses, boxes, width, height)
    lengths = extents[:, 2] - extents[:, 0]  # NaN where part of the robot is behind the eye (the fit check names it)
    shortest = int(np.nanargmin(lengths)) if not np.isnan(lengths).all() else 0
    links = [geometry.link_names.index(FRONT_BODY), geometry.link_names.index(REAR_BODY)]
    ends = chassis_ends(geometry)
    moved = image_points(view_projections, poses, links, ends, width, height)
    held = image_points(view_projections, straight, links, ends, width, height)
    displacement = moved - held  # (n, 2 ends, 2)
    peak = int(np.argmax(np.linalg.norm(displacement, axis=-1).max(axis=1)))
    return PanelLegibility(
        length_px=(float(np.nanmin(lengths)), float(np.nanmedian(lengths)), float(np.nanmax(lengths))),
        shortest_s=float(times[shortest]),
        head_px=peak_to_peak(displacement[:, 0]),
        hips_px=peak_to_peak(displacement[:, 1]),
        spine_peak_s=float(times[peak]),
    )


def legibility_problem(
    names: Sequence[str],
    figures: Sequence[PanelLegibility],
    settings: RenderSettings,
    straight: Sequence[int] = (),
    exempt: int | None = None,
) -> str | None:
    """Why a clip's robot or spine would be too small to judge by the `[render]` thresholds, or None;
    names the first panel. The `straight` panels (the baseline's) skip the spine's threshold, `exempt` both."""
    for position, (name, figure) in enumerate(zip(names, figures, strict=True)):
        if position == exempt:
            continue
        where = f"the robot in the {POSITIONS[position]} panel ({name})"
        if figure.length_px[0] < settings.min_robot_px:
            return (
                f"{where} is {figure.length_px[0]:.1f} px long at t = {figure.shortest_s:.2f} s, "
                f"under [render] min_robot_px = {settings.min_robot_px}"
            )
        largest = max(figure.head_px, figure.hips_px)
        if position not in straight and largest < settings.min_spine_px:
            return (
                f"{where} moves its spine at most {largest:.1f} px (farthest at t = {figure.spine_peak_s:.2f} s), "
                f"under [render] min_spine_px = {settings.min_spine_px}"
            )
    return None
