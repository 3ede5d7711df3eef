"""Small outside clips for the from-clips tests: FFmpeg's lavfi test sources (through PyAV), written as H.264 MP4."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import av


def lavfi_clip(
    path: Path,
    seconds: float = 1.0,
    size: tuple[int, int] = (64, 48),
    fps: int = 10,
    audio: bool = False,
    pattern: str = "testsrc",
) -> Path:
    """A lavfi `pattern` (testsrc: a moving colour pattern with a counter; testsrc2, smptebars, rgbtestsrc, ...)
    of `seconds` at `size` and `fps`; with `audio`, a sine tone beside it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    width, height = size
    with av.open(str(path), mode="w") as output:
        video = output.add_stream("libx264", rate=Fraction(fps), options={"preset": "ultrafast"})
        video.width, video.height, video.pix_fmt = width, height, "yuv420p"
        tone = output.add_stream("aac", rate=44100) if audio else None
        with av.open(f"{pattern}=size={width}x{height}:rate={fps}:duration={seconds}", format="lavfi") as source:
            for frame in source.decode(video=0):
                output.mux(video.encode(frame.reformat(format="yuv420p")))
        output.mux(video.encode(None))
        if tone is not None:
            resampler = av.AudioResampler("fltp", "mono", 44100)
            with av.open(f"sine=frequency=440:duration={seconds}", format="lavfi") as sine:
                for frame in sine.decode(audio=0):
                    frame.pts = None
                    for resampled in resampler.resample(frame):
                        output.mux(tone.encode(resampled))
            output.mux(tone.encode(None))
    return path
