"""Clips that browsers play, VP9/WebM and H.264/MP4, written atomically, and read back frame by frame.

PyAV encodes: FFmpeg's libvpx for WebM and libx264 (in PyAV's wheels) for MP4.
OpenCV's VP90 writer runs at about 16 fps here and exposes no speed setting.
libvpx's realtime mode at cpu-used 6 encodes 100-180 frames/s of 640x480 on one
core (less when the ground moves) with the same PSNR (about 40 dB on our scenes
at crf 16) as its "good" mode at 25 frames/s, for files about 1.5 times larger.
The MP4, the stimuli's one format by default since every current browser plays H.264, is
yuv420p, High profile, its index (`moov`) before the media data (faststart) so playback
starts before the download ends; x264's superfast preset at crf 21 encodes a 1284x720 triad
1.7 times faster than veryfast did, at a higher PSNR and SSIM (bench/encoding.py, docs/render.md).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import av
import numpy as np

from spinestudy.errors import SpineStudyError
from spinestudy.files import write_atomic

CLIP_CRF = 30  # VP9 constant quality: lower is better
_ENCODER_OPTIONS = {"deadline": "realtime", "cpu-used": "6", "row-mt": "1", "b": "0"}


@dataclass(frozen=True)
class Encoding:
    """How one file format is written: container, codec and their options."""

    container: str
    codec: str
    options: Mapping[str, str]
    container_options: Mapping[str, str] = field(default_factory=dict)


# One thread for x264 (the stimuli's process pool already uses every core) and a bit-exact WebM
# muxer (no random segment id): the same frames give the same bytes, so a remade clip keeps its hash.
ENCODINGS = {
    "webm": Encoding("webm", "libvpx-vp9", {**_ENCODER_OPTIONS, "crf": str(CLIP_CRF)}, {"fflags": "+bitexact"}),
    "mp4": Encoding(
        "mp4",
        "libx264",
        {"preset": "superfast", "crf": "21", "profile": "high", "threads": "1"},  # bench/encoding.py, docs/render.md
        {"movflags": "+faststart"},
    ),
}
CODEC_NAMES = {"webm": "vp9", "mp4": "h264"}  # as a decoder reports them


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
                stream = container.add_stream(
                    "libvpx-vp9", rate=Fraction(fps), options={**_ENCODER_OPTIONS, "crf": str(crf)}
                )
                stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
            container.mux(stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")))
            count += 1
        if stream is None:
            raise SpineStudyError(f"no frames to encode into {path}")
        container.mux(stream.encode(None))
    return VideoInfo(width, height, fps, count)


def i420_frame(planes: tuple[np.ndarray, np.ndarray, np.ndarray]) -> av.VideoFrame:
    """A yuv420p frame from its Y (h, w), U and V (h/2, w/2) planes."""
    y, u, v = planes
    height, width = y.shape
    packed = np.concatenate([y.ravel(), u.ravel(), v.ravel()]).reshape(height * 3 // 2, width)
    return av.VideoFrame.from_ndarray(packed, format="yuv420p")


def i420_planes(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Y, U and V planes of an RGB uint8 frame (BT.601, as FFmpeg converts by default)."""
    height, width = rgb.shape[:2]
    check_size(width, height)
    packed = av.VideoFrame.from_ndarray(rgb, format="rgb24").reformat(format="yuv420p").to_ndarray().ravel()
    luma, chroma = height * width, (height // 2) * (width // 2)
    return (
        packed[:luma].reshape(height, width),
        packed[luma : luma + chroma].reshape(height // 2, width // 2),
        packed[luma + chroma :].reshape(height // 2, width // 2),
    )


def encode_formats(
    frames: Iterable[av.VideoFrame], paths: Mapping[str, Path], fps: int, encodings: Mapping[str, Encoding] = ENCODINGS
) -> VideoInfo:
    """Encode the same yuv420p frames into one file per format at once (`encodings`: how each format is
    written, the shipped ENCODINGS unless a benchmark compares others); every file appears once all are complete."""
    for path in paths.values():
        Path(path).parent.mkdir(parents=True, exist_ok=True)
    written: list[VideoInfo] = []
    _write_all(list(paths.items()), {}, lambda partials: written.append(_encode_all(frames, partials, fps, encodings)))
    return written[0]


def _write_all(
    pending: list[tuple[str, Path]], partials: dict[str, Path], write: Callable[[dict[str, Path]], object]
) -> None:
    if not pending:
        write(partials)
        return
    (name, path), rest = pending[0], pending[1:]
    write_atomic(path, lambda partial: _write_all(rest, {**partials, name: partial}, write))


def _encode_all(
    frames: Iterable[av.VideoFrame], partials: Mapping[str, Path], fps: int, encodings: Mapping[str, Encoding]
) -> VideoInfo:
    containers = {
        name: av.open(
            str(path),
            mode="w",
            format=encodings[name].container,
            container_options=dict(encodings[name].container_options),
        )
        for name, path in partials.items()
    }
    try:
        streams: dict[str, av.video.stream.VideoStream] = {}
        count, width, height = 0, 0, 0
        for frame in frames:
            if not streams:
                width, height = frame.width, frame.height
                check_size(width, height)
                for name, container in containers.items():
                    encoding = encodings[name]
                    stream = container.add_stream(encoding.codec, rate=Fraction(fps), options=dict(encoding.options))
                    if not isinstance(stream, av.video.stream.VideoStream):
                        raise SpineStudyError(f"{encoding.codec} is not a video codec")
                    stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
                    streams[name] = stream
            for name, stream in streams.items():
                containers[name].mux(stream.encode(frame))
            count += 1
        if not streams:
            raise SpineStudyError(f"no frames to encode into {', '.join(map(str, partials.values()))}")
        for name, stream in streams.items():
            containers[name].mux(stream.encode(None))
    finally:
        for container in containers.values():
            container.close()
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
        if fps is None:
            raise SpineStudyError(f"{path} does not say its frame rate")
        return stream.codec_context.width, stream.codec_context.height, round(float(fps))
