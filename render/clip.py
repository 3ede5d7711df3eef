"""One run log -> one clip: plan the shot (frames and camera), draw it, encode it.

A shot's camera is fixed at the eye and looks at a target per frame, with a
field of view per frame. For a single clip the target is the run's own smoothed
base path; `shared_camera` gives every shot of a gait the same eye and the mean
path, which the stimuli use so that all strategies of a gait are filmed
identically; `frame_shots` adds the zoom that keeps the robot's projected length
(camera `mode = "zoom"`, the default). A shot may be drawn whole or as its
central panel only (the stimuli's triads show the central panel_width columns).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from render.camera import CameraSettings, eye_position, look_at, panel_projection, zoom_fov
from render.framing import LinkBoxes, link_corners, outline_extents
from render.meshes import robot_geometry
from render.playback import Motion, frame_times, link_pose_frames, link_pose_stack, resample, tracking_path
from render.scene import SceneRenderer
from render.video import CLIP_CRF, VideoInfo, check_size, encode_clip
from sim.control.model import ACTUATED, RobotModel, load_robot
from sim.runs.runlog import read_run
from spinestudy.study import RenderSettings


def load_motion(run_dir: Path) -> Motion:
    """The base pose and joint angles of a run log (validated by sim.runs.runlog)."""
    table = read_run(run_dir).timeseries
    return Motion(
        t=table["t"].to_numpy(float),
        base_pos=table[["base_x", "base_y", "base_z"]].to_numpy(float),
        base_rpy=table[["base_roll", "base_pitch", "base_yaw"]].to_numpy(float),
        q=table[[f"q_{joint}" for joint in ACTUATED]].to_numpy(float),
    )


@dataclass(frozen=True)
class Shot:
    """What to draw: the motion at every frame, and where the camera is and looks."""

    motion: Motion  # one row per frame
    eye: np.ndarray  # (3,) world
    targets: np.ndarray  # (frames, 3) world look-at points
    fov_deg: np.ndarray  # (frames,) vertical field of view

    @property
    def frames(self) -> int:
        return len(self.motion.t)

    @property
    def start_s(self) -> float:
        return float(self.motion.t[0])


def plan_shot(motion: Motion, fps: int, camera: CameraSettings) -> Shot:
    """The frames of a run and a camera that tracks its own path at the camera's fixed field of view."""
    frames = resample(motion, frame_times(motion.duration_s, fps, float(motion.t[0])))
    fov = np.full(len(frames.t), camera.fov_deg)
    return Shot(frames, eye_position(camera, frames.base_pos[0]), tracking_path(frames, camera), fov)


def shared_camera(shots: Sequence[Shot]) -> list[Shot]:
    """The same eye and look-at path for every shot: their means, over the frames all of them have.

    Shots keep their own length: that triads' panels have equal frame counts is a
    stimulus check (render/checks.py) that names a short run, not a silent cut.
    """
    count = min(shot.frames for shot in shots)
    eye = np.mean([shot.eye for shot in shots], axis=0)
    mean = np.mean([shot.targets[:count] for shot in shots], axis=0)
    return [replace(shot, eye=eye, targets=np.vstack([mean, shot.targets[count:]])) for shot in shots]


def view_projections(shot: Shot, settings: RenderSettings, camera: CameraSettings, width: int) -> np.ndarray:
    """(frames, 4, 4) projection @ view of every frame of the shot, drawn `width` columns wide."""
    return np.stack(
        [
            panel_projection(camera, settings.width, settings.height, width, float(shot.fov_deg[i]))
            @ look_at(shot.eye, shot.targets[i])
            for i in range(shot.frames)
        ]
    )


def drawn_width(settings: RenderSettings, panel: bool) -> int:
    return settings.panel_width if panel and settings.panel_width else settings.width


def robot_lengths(
    shot: Shot, poses: np.ndarray, boxes: LinkBoxes, settings: RenderSettings, camera: CameraSettings, width: int
) -> np.ndarray:
    """(frames,) the robot's projected length in px: the width of its outline (its boxes' corners) on screen."""
    extents = outline_extents(view_projections(shot, settings, camera, width), poses, boxes, width, settings.height)
    return extents[:, 2] - extents[:, 0]


def frame_shots(
    shots: Sequence[Shot],
    model: RobotModel,
    link_names: tuple[str, ...],
    boxes: LinkBoxes,
    settings: RenderSettings,
    camera: CameraSettings,
    panel: bool = True,
) -> list[Shot]:
    """The shots filmed from one camera path: the shared eye and look-at path, and in zoom mode one field of
    view per frame, from the shots' mean projected length, that keeps it at `robot_share` of the drawn width."""
    shared = shared_camera(shots)
    if camera.mode == "original":
        return shared
    width = drawn_width(settings, panel)
    count = min(shot.frames for shot in shared)
    lengths = [
        robot_lengths(shot, link_pose_frames(model, link_names, shot.motion), boxes, settings, camera, width)[:count]
        for shot in shared
    ]
    times = shared[0].motion.t[:count]
    fov = zoom_fov(times, np.mean(lengths, axis=0), camera.fov_deg, camera.robot_share * width, camera.zoom_smoothing_s)
    return [replace(shot, fov_deg=np.concatenate([fov, np.full(shot.frames - count, fov[-1])])) for shot in shared]


def draw_shot(
    model: RobotModel, shot: Shot, settings: RenderSettings, camera: CameraSettings, panel: bool = False
) -> Iterator[np.ndarray]:
    """RGB frames of the shot, the whole frame or its central panel.

    The OSMesa context lives as long as the iteration.
    """
    width = drawn_width(settings, panel)
    renderer = SceneRenderer(model, width, settings.height, settings.robot_look, settings.supersample)
    m = shot.motion
    try:
        for i in range(shot.frames):
            links = link_pose_stack(model, renderer.link_names, m.base_pos[i], m.base_rpy[i], m.q[i])
            projection = panel_projection(camera, settings.width, settings.height, width, float(shot.fov_deg[i]))
            yield renderer.draw(links, shot.eye, look_at(shot.eye, shot.targets[i]), projection)
    finally:
        renderer.free()


def render_run(run_dir: Path, out: Path, settings: RenderSettings, camera: CameraSettings) -> VideoInfo:
    """Render one run to the WebM `out` (atomically), the camera tracking the run's own path."""
    check_size(settings.width, settings.height)
    model = load_robot()
    geometry = robot_geometry(model, settings.robot_look)
    (shot,) = frame_shots(
        [plan_shot(load_motion(run_dir), settings.fps, camera)],
        model,
        geometry.link_names,
        link_corners(geometry),
        settings,
        camera,
        panel=False,
    )
    return encode_clip(draw_shot(model, shot, settings, camera), out, settings.fps, CLIP_CRF)
