"""Panels drawn once, composed into every clip that shows them.

A run's panel (the central 256 of 640 px a triad shows) is rendered once into
a raw yuv420p file: each frame's Y, U and V planes, back to back. Every clip
that shows the run reads it through a memory map and lays its three panels side
by side plane by plane, so a triad's frames are built without decoding any
video, and the only lossy step is the final encode. Both panel widths and
heights are even, so the chroma planes of the panels tile exactly.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import av
import cv2
import numpy as np

from render.camera import CameraSettings
from render.clip import Shot, draw_shot
from render.video import ENCODINGS, Encoding, VideoInfo, encode_formats, i420_frame, i420_planes
from sim.control.model import load_robot
from spinestudy.files import write_atomic
from spinestudy.study import RenderSettings

SHEET_TIMES_S = (0.0, 2.5, 5.0, 7.5, 10.0)  # the review page's contact sheet
SHEET_HEIGHT = 240  # px per frame on the contact sheet


@dataclass(frozen=True)
class PanelStore:
    """A rendered panel on disk: `frames` yuv420p frames of width x height."""

    path: Path
    frames: int
    width: int
    height: int

    @property
    def frame_bytes(self) -> int:
        return self.width * self.height * 3 // 2

    def planes(self, index: int, data: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Views of frame `index`'s Y, U and V planes in the mapped file `data`."""
        w, h = self.width, self.height
        frame = data[index]
        luma, chroma = w * h, (w // 2) * (h // 2)
        return (
            frame[:luma].reshape(h, w),
            frame[luma : luma + chroma].reshape(h // 2, w // 2),
            frame[luma + chroma :].reshape(h // 2, w // 2),
        )

    def open(self) -> np.ndarray:
        return np.memmap(self.path, dtype=np.uint8, mode="r", shape=(self.frames, self.frame_bytes))


class Panel(Protocol):
    """A panel drawn once into its store: a simulated run's shot (render/stimuli.py) or an outside clip
    (render/source_clips.py); everything after the store is the same code for both."""

    @property
    def key(self) -> str: ...  # covers everything its pixels depend on

    @property
    def frames(self) -> int: ...

    def job(
        self, settings: RenderSettings, camera: CameraSettings, store: PanelStore
    ) -> tuple[Callable[..., Any], tuple[Any, ...]]: ...  # a worker's function and its arguments


def render_panel(shot: Shot, settings: RenderSettings, camera: CameraSettings, store: PanelStore) -> PanelStore:
    """A worker's job: draw the shot's panel into `store.path` (atomically)."""

    def write(partial: Path) -> None:
        with partial.open("wb") as handle:
            for frame in draw_shot(load_robot(), shot, settings, camera, panel=True):
                for plane in i420_planes(frame):
                    handle.write(plane.tobytes())

    store.path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(store.path, write)
    return store


def composed_frames(stores: Sequence[PanelStore]) -> Iterator[av.VideoFrame]:
    """The clip's frames: its panels side by side, left to right, as yuv420p."""
    maps = [store.open() for store in stores]
    for index in range(stores[0].frames):
        planes = [store.planes(index, data) for store, data in zip(stores, maps, strict=True)]
        yield i420_frame(tuple(np.hstack([p[k] for p in planes]) for k in range(3)))  # type: ignore[arg-type]


def sheet_indices(frames: int, fps: int) -> list[int]:
    """Frames at SHEET_TIMES_S, the last one held if the clip is shorter."""
    return [min(frames - 1, round(t * fps)) for t in SHEET_TIMES_S]


def encode_clip_files(
    stores: Sequence[PanelStore],
    paths: dict[str, Path],
    fps: int,
    sheet: Path,
    encodings: Mapping[str, Encoding] = ENCODINGS,
) -> VideoInfo:
    """A worker's job: compose and encode one clip in every format, and its contact sheet beside."""
    wanted = set(sheet_indices(stores[0].frames, fps))
    kept: dict[int, np.ndarray] = {}

    def frames() -> Iterator[av.VideoFrame]:
        for index, frame in enumerate(composed_frames(stores)):
            if index in wanted:
                kept[index] = frame.to_ndarray(format="rgb24")
            yield frame

    info = encode_formats(frames(), paths, fps, encodings)
    row = [kept[i] for i in sheet_indices(stores[0].frames, fps)]
    scale = SHEET_HEIGHT / row[0].shape[0]
    image = np.hstack([cv2.resize(frame, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) for frame in row])
    _ok, data = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 88])
    sheet.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(sheet, lambda partial: partial.write_bytes(data.tobytes()))
    return info
