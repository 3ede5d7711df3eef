"""Outside clips into panel stores: what drawing a researcher's own clip costs, at two source sizes.

Writes two 10 s, 30 fps lavfi `testsrc2` clips (H.264, untimed): 1920x1080, a camera's full HD, and
960x540, the size `spinestudy film-runs` films the shipped study at. Then, in alternating rounds so
that a change in the machine's load touches both alike, draws each into a 300x540 panel store as
`spinestudy stimuli --from-clips` does (render/source_clips.py: decode, sample at 30 fps, scale to
cover, crop, yuv420p) and prints CPU seconds per panel and frames per CPU second, with the load.

    nice -n 5 .venv/bin/python bench/source_clips.py [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from fractions import Fraction
from pathlib import Path

import av

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

SIZES = {"1920x1080": (1920, 1080), "960x540": (960, 540)}
SECONDS, FPS = 10, 30


def write_clip(path: Path, size: tuple[int, int]) -> None:
    with av.open(str(path), mode="w") as output:
        stream = output.add_stream("libx264", rate=Fraction(FPS), options={"preset": "veryfast", "crf": "20"})
        stream.width, stream.height, stream.pix_fmt = *size, "yuv420p"
        source = f"testsrc2=size={size[0]}x{size[1]}:rate={FPS}:duration={SECONDS}"
        with av.open(source, format="lavfi") as frames:
            for frame in frames.decode(video=0):
                output.mux(stream.encode(frame.reformat(format="yuv420p")))
        output.mux(stream.encode(None))


def main() -> None:
    from render.panels import PanelStore
    from render.source_clips import ClipRow, film_panel, probe_clip

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        clips = {}
        for name, size in SIZES.items():
            write_clip(folder / f"{name}.mp4", size)
            clips[name] = probe_clip(ClipRow("fixed", "walk", folder / f"{name}.mp4", None, name), SECONDS)
        seconds: dict[str, list[float]] = {name: [] for name in SIZES}
        for _ in range(args.rounds):
            for name, clip in clips.items():
                store = PanelStore(folder / f"{name}.yuv", SECONDS * FPS, 300, 540)
                start = time.process_time()
                film_panel(clip, FPS, store)
                seconds[name].append(time.process_time() - start)
                store.path.unlink()
        print(f"load average {os.getloadavg()[0]:.1f}; {args.rounds} rounds; a 300x540 panel of {SECONDS * FPS} frames")
        for name, measured in seconds.items():
            best = min(measured)
            print(
                f"{name:>10}: {best:.2f} CPU s per panel (best of {len(measured)}), "
                f"{SECONDS * FPS / best:.0f} frames/CPU s"
            )


if __name__ == "__main__":
    main()
