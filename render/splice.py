"""Three clips side by side, left to right: what a participant sees in one trial.

Each panel is cropped to its central columns, as the original study did (256 of
640 px), so the three robots sit close together. Nothing is drawn on top: no
label may tell a participant which panel is which.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from render.video import CLIP_CRF, VideoInfo, encode_clip, read_frames, video_format
from spinestudy.errors import SpineStudyError

PANELS = 3
DEFAULT_PANEL_WIDTH = 256


def central_crop(frame: np.ndarray, panel_width: int) -> np.ndarray:
    """The central panel_width columns of a frame; 0 keeps the full width."""
    width = frame.shape[1]
    if panel_width == 0 or panel_width == width:
        return frame
    left = (width - panel_width) // 2
    return frame[:, left : left + panel_width]


def splice_frames(frames: Sequence[np.ndarray], panel_width: int) -> np.ndarray:
    return np.ascontiguousarray(np.hstack([central_crop(frame, panel_width) for frame in frames]))


def _check_inputs(formats: Sequence[tuple[int, int, int]], paths: Sequence[Path], panel_width: int) -> None:
    if len({(height, fps) for _, height, fps in formats}) != 1:
        sizes = ", ".join(f"{p.name}: {w}x{h} at {fps} fps" for p, (w, h, fps) in zip(paths, formats, strict=True))
        raise SpineStudyError(f"clips to splice need the same height and frame rate, got {sizes}")
    narrowest = min(width for width, _, _ in formats)
    if panel_width < 0 or panel_width > narrowest or panel_width % 2:
        raise SpineStudyError(
            f"panel width {panel_width} must be even and between 0 and the narrowest clip's {narrowest} px"
        )


def spliced_frames(paths: Sequence[Path], panel_width: int) -> Iterator[np.ndarray]:
    """Frames of the spliced clip; it ends with the shortest input, so every panel is always moving."""
    readers = [read_frames(path) for path in paths]
    for frames in zip(*readers, strict=False):  # the shortest input ends the clip
        yield splice_frames(frames, panel_width)


def splice_clips(
    paths: Sequence[Path], out: Path, panel_width: int = DEFAULT_PANEL_WIDTH, crf: int = CLIP_CRF
) -> VideoInfo:
    """Write the clips side by side into `out` (atomically) and return what was written."""
    paths = [Path(p) for p in paths]
    if len(paths) != PANELS:
        raise SpineStudyError(f"a triad has {PANELS} panels; got {len(paths)} clips")
    formats = [video_format(path) for path in paths]
    _check_inputs(formats, paths, panel_width)
    return encode_clip(spliced_frames(paths, panel_width), out, formats[0][2], crf)
