"""Encoder settings for the stimuli: speed against quality on a real triad, at the old and the new size.

Renders one triad of the shipped study's trot (10 s, 30 fps; the baseline and two strategies,
from the cached or freshly simulated runs) into panel stores once, untimed, then encodes the
composed frames with each candidate setting of libvpx-vp9 and libx264 in this process and
decodes them back. Prints, per setting: encoding CPU seconds and frames per CPU second, file
size, and PSNR and SSIM of the luma against the frames as rendered (SSIM: Gaussian 11x11,
sigma 1.5, as Wang et al.; the mean over every frame). Candidates run alternately in rounds,
so a change in the machine's load touches all of them alike.

    nice -n 5 .venv/bin/python bench/encoding.py [--runs DIR] [--size 1280x720:428] [--rounds 2]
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
import cv2
import numpy as np

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

WEBM_MUXER = {"fflags": "+bitexact"}


def vp9(cpu_used: str, crf: str) -> tuple[str, str, dict[str, str], dict[str, str]]:
    options = {"deadline": "realtime", "cpu-used": cpu_used, "row-mt": "1", "b": "0", "crf": crf}
    return "webm", "libvpx-vp9", options, WEBM_MUXER


def x264(preset: str, crf: str) -> tuple[str, str, dict[str, str], dict[str, str]]:
    return "mp4", "libx264", {"preset": preset, "crf": crf, "profile": "high", "threads": "1"}, {}


CANDIDATES = {  # "today": the settings main shipped
    "vp9 today (realtime, cpu-used 6, crf 30)": vp9("6", "30"),
    "vp9 realtime, cpu-used 8, crf 30": vp9("8", "30"),
    "x264 today (veryfast, crf 21)": x264("veryfast", "21"),
    "x264 faster, crf 21": x264("faster", "21"),
    "x264 superfast, crf 21": x264("superfast", "21"),
    "x264 superfast, crf 19": x264("superfast", "19"),
    "x264 superfast, crf 23": x264("superfast", "23"),
    "x264 ultrafast, crf 18": x264("ultrafast", "18"),
    "x264 ultrafast, crf 23": x264("ultrafast", "23"),
    "x264 ultrafast, crf 26": x264("ultrafast", "26"),
}


def ssim(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a.astype(np.float64), b.astype(np.float64)
    c1, c2 = (0.01 * 255) ** 2, (0.03 * 255) ** 2

    def blur(x: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(x, (11, 11), 1.5)

    mu_a, mu_b = blur(a), blur(b)
    var_a, var_b, cov = blur(a * a) - mu_a**2, blur(b * b) - mu_b**2, blur(a * b) - mu_a * mu_b
    index = ((2 * mu_a * mu_b + c1) * (2 * cov + c2)) / ((mu_a**2 + mu_b**2 + c1) * (var_a + var_b + c2))
    return float(index.mean())


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float(10 * np.log10(255**2 / mse)) if mse else float("inf")


def encode(frames: list[av.VideoFrame], path: Path, fps: int, setting: tuple) -> tuple[float, float]:
    container_name, codec, options, container_options = setting
    wall, cpu = time.perf_counter(), time.process_time()
    with av.open(str(path), "w", format=container_name, container_options=container_options) as container:
        stream = container.add_stream(codec, rate=Fraction(fps), options=options)
        stream.width, stream.height, stream.pix_fmt = frames[0].width, frames[0].height, "yuv420p"
        for frame in frames:
            container.mux(stream.encode(frame))
        container.mux(stream.encode(None))
    return time.perf_counter() - wall, time.process_time() - cpu


def quality(path: Path, luma: list[np.ndarray]) -> tuple[float, float]:
    with av.open(str(path)) as container:
        decoded = [f.to_ndarray(format="yuv420p")[: luma[0].shape[0]] for f in container.decode(video=0)]
    assert len(decoded) == len(luma), (len(decoded), len(luma))
    return float(np.mean([psnr(a, b) for a, b in zip(luma, decoded, strict=True)])), float(
        np.mean([ssim(a, b) for a, b in zip(luma, decoded, strict=True)])
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, help="a stimuli folder's runs/ with the shipped study's trot runs")
    parser.add_argument("--size", default="1280x720:428", help="frame WxH and panel width (768x480 today: 640x480:256)")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--only", nargs="*", help="candidate names to measure (a prefix each)")
    args = parser.parse_args()

    from render.camera import CameraSettings
    from render.panels import composed_frames, render_panel
    from render.stimuli import PanelStore, plan_panels
    from sim.runs.runlog import read_run
    from spinestudy.study import load_study

    frame, panel = args.size.split(":")
    width, height = (int(x) for x in frame.split("x"))
    study = load_study(Path("data/study.toml"))
    study = study.model_copy(
        update={"render": study.render.model_copy(update={"width": width, "height": height, "panel_width": int(panel)})}
    )
    runs = {
        (m.meta.gait, m.meta.strategy): m.run_dir
        for m in (read_run(d) for d in args.runs.iterdir() if d.is_dir())
        if m.meta.gait == "trot"
    }
    camera = CameraSettings()
    panels = plan_panels(study, runs, camera)
    chosen = [("trot", ("trot", name)) for name in ("fixed", "time-opt", "foot")]
    candidates = {k: v for k, v in CANDIDATES.items() if not args.only or any(k.startswith(o) for o in args.only)}
    print(f"load before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory() as folder:
        stores = []
        for index, key in enumerate(chosen):
            store = PanelStore(Path(folder) / f"{index}.yuv", panels[key].shot.frames, int(panel), height)
            stores.append(render_panel(panels[key].shot, study.render, camera, store))
        frames = list(composed_frames(stores))
        luma = [f.to_ndarray(format="yuv420p")[:height].copy() for f in frames]
        print(f"triad {frames[0].width}x{frames[0].height}, {len(frames)} frames (trot: fixed, time-opt, foot)")
        times: dict[str, list[float]] = {name: [] for name in candidates}
        for _ in range(args.rounds):
            for name, setting in candidates.items():
                path = Path(folder) / f"clip.{setting[0]}"
                times[name].append(encode(frames, path, study.render.fps, setting)[1])
        for name, setting in candidates.items():
            path = Path(folder) / f"clip.{setting[0]}"
            encode(frames, path, study.render.fps, setting)
            p, s = quality(path, luma)
            cpu = min(times[name])
            print(
                f"{name:<42} {cpu:6.2f} s CPU ({len(frames) / cpu:6.1f} fps/CPU s)  {path.stat().st_size / 1e6:5.2f} MB"
                f"  PSNR {p:5.2f} dB  SSIM {s:.4f}"
            )
    print(f"load after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
