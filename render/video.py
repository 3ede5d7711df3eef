"""VP9/WebM clips that browsers play, written atomically, and read back frame by frame.

PyAV (FFmpeg's libvpx) encodes: OpenCV's VP90 writer runs at about 16 fps here
and exposes no speed setting. libvpx's realtime mode at cpu-used 6 encodes
100-180 frames/s of 640x480 on one core (less when the ground moves) with the same
PSNR (about 40 dB on our scenes at crf 16) as its "good" mode at 25 frames/s, for
files about 1.5 times larger.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import av
import numpy as np

from spinestudy.errors import SpineStudyError
from spinestudy.files import write_atomic

# crf: lower is better; masters are re-encoded by the splicer, so they keep more detail
MASTER_CRF = 16
CLIP_CRF = 30
_ENCODER_OPTIONS = {"deadline": "realtime", "cpu-used": "6", "row-mt": "1", "b": "0"}


@dataclass(frozen=True)
class VideoInfo:
    width: int
    height: int
    fps: int
    frames: int

    @property
    def duration_s(self) -> float:
        return self.frames / self.fps


def check_size(width: int, height: int) -> None:
    """VP9 in 4:2:0 needs even sides."""
    if width % 2 or height % 2 or width < 16 or height < 16:
        raise SpineStudyError(f"video size {width}x{height} must be even and at least 16 pixels per side")


def encode_clip(frames: Iterable[np.ndarray], path: Path, fps: int, crf: int = CLIP_CRF) -> VideoInfo:
    """Encode RGB uint8 frames to VP9 WebM; the file appears only once complete."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    written: list[VideoInfo] = []
    write_atomic(path, lambda partial: written.append(_encode(frames, partial, fps, crf)))
    return written[0]


def _encode(frames: Iterable[np.ndarray], path: Path, fps: int, crf: int) -> VideoInfo:
    count, width, height = 0, 0, 0
    with av.open(str(path), mode="w", format="webm") as container:
        stream = None
        for frame in frames:
            if stream is None:
                height, width = frame.shape[:2]
                check_size(width, height)
                stream = container.add_stream("libvpx-vp9", rate=Fraction(fps), options={**_ENCODER_OPTIONS, "crf": str(crf)})
                stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
            container.mux(stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")))
            count += 1
        if stream is None:
            raise SpineStudyError(f"no frames to encode into {path}")
        container.mux(stream.encode(None))
    return VideoInfo(width, height, fps, count)


def read_frames(path: Path) -> Iterator[np.ndarray]:
    """Decoded RGB uint8 frames of a clip, in order."""
    with _open(path) as container:
        for frame in container.decode(video=0):
            yield frame.to_ndarray(format="rgb24")


def _open(path: Path) -> av.container.InputContainer:
    try:
        container = av.open(str(path))
    except (FileNotFoundError, av.error.FileNotFoundError):
        raise SpineStudyError(f"clip not found: {path}") from None
    except av.error.FFmpegError as err:
        raise SpineStudyError(f"{path} is not a readable video: {err}") from None
    if not container.streams.video:
        container.close()
        raise SpineStudyError(f"{path} has no video stream")
    return container


def video_format(path: Path) -> tuple[int, int, int]:
    """(width, height, fps) from the clip's header."""
    with _open(path) as container:
        stream = container.streams.video[0]
        fps = stream.average_rate or stream.guessed_rate
        return stream.codec_context.width, stream.codec_context.height, round(float(fps))


def probe(path: Path) -> VideoInfo:
    """Size, frame rate and frame count of a clip as decoded (WebM headers carry no frame count)."""
    width, height, fps = video_format(path)
    return VideoInfo(width, height, fps, sum(1 for _ in read_frames(path)))
