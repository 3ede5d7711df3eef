"""What the tests read from a written clip: its codec, and its frames counted by decoding them."""

from __future__ import annotations

from pathlib import Path

import av

from render.video import VideoInfo, read_frames, video_format


def codec_of(path: Path) -> tuple[str, str]:
    """(codec name, pixel format) of a clip's video stream, from its header."""
    with av.open(str(path)) as container:
        context = container.streams.video[0].codec_context
        return context.name, str(context.pix_fmt)


def probe(path: Path) -> VideoInfo:
    """Size, frame rate and frame count of a clip as decoded (WebM headers carry no frame count)."""
    width, height, fps = video_format(path)
    return VideoInfo(width, height, fps, sum(1 for _ in read_frames(path)))
