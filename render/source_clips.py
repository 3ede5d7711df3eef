"""A researcher's own filmed clips as a study's panels: the clip table read, every clip checked, each drawn once.

A study whose `[stimuli] source` is "clips" (or `spinestudy stimuli --from-clips DIR`) films no runs:
each (condition, gait) of the study, the baseline and every strategy in every gait of `[gaits]`, is
one video file in DIR, listed in DIR/clips.csv (`condition,gait,file[,cot]`) or, without it, named
DIR/GAIT/CONDITION.EXT. Every check runs before anything is built, and the first problem stops the
build in one line naming the file (docs/study-config.md lists them). A checked clip then becomes a
panel store like a simulated run's (render/panels.py): its frames at t = k / fps from its first frame,
scaled to cover the panel and cropped to its centre, so that composing, encoding, hashing, the
manifest and the review page are the simulated path's own code.

Within a gait every clip must have one frame rate and one frame size: the panels of a triad are
compared side by side, and a panel resampled or rescaled differently from its neighbours would show
the difference instead of the gait. Across gaits they may differ; each is sampled at the study's
`[render] fps` (the frame on screen at each time) and scaled to the panel.
"""

from __future__ import annotations

import csv
import logging
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import av
import cv2
import numpy as np

from render.camera import CameraSettings
from render.panels import PanelStore
from render.review import PanelReview
from render.video import i420_planes
from spinestudy.errors import SpineStudyError
from spinestudy.files import file_sha256, write_atomic
from spinestudy.study import RenderSettings, Study

CLIP_TABLE = "clips.csv"
COLUMNS = ("condition", "gait", "file")
OPTIONAL_COLUMNS = ("cot",)
VIDEO_SUFFIXES = (".mp4", ".m4v", ".mov", ".mkv", ".webm", ".avi")  # what DIR/GAIT/CONDITION.EXT may end with

SourceKey = tuple[str, str]  # (gait, condition), as a simulated run is (gait, strategy)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ClipRow:
    """One line of the clip table: a condition's clip of a gait, and its cost of transport if measured."""

    condition: str
    gait: str
    path: Path
    cot: float | None
    where: str  # how errors name the line: "DIR/clips.csv line 3", or the file itself


@dataclass(frozen=True)
class SourceClip:
    """A checked outside clip: its file, its content's SHA-256, and the stream's size, rate and length."""

    condition: str
    gait: str
    path: Path
    sha256: str
    cot: float | None
    width: int
    height: int
    fps: Fraction
    duration_s: float
    audio: bool

    def provenance(self) -> dict[str, Any]:
        """What the manifest records of the panel's source (docs/stimulus-manifest.md)."""
        return {
            "file": self.path.name,
            "sha256": self.sha256,
            "width": self.width,
            "height": self.height,
            "fps": round(float(self.fps), 3),
            "duration_s": round(self.duration_s, 3),
            "cot": self.cot,
        }


def read_clip_table(folder: Path) -> list[ClipRow]:
    """The clips of `folder`: its clips.csv, else its GAIT/CONDITION.EXT files."""
    folder = Path(folder)
    if not folder.is_dir():
        raise SpineStudyError(f"clips folder not found: {folder}")
    table = folder / CLIP_TABLE
    if table.is_file():
        return _table_rows(table)
    rows = [
        ClipRow(path.stem, path.parent.name, path, None, str(path))
        for path in sorted(folder.glob("*/*"))
        if path.suffix.lower() in VIDEO_SUFFIXES
    ]
    if not rows:
        raise SpineStudyError(f"{folder}: no {CLIP_TABLE} and no GAIT/CONDITION.mp4 files (docs/study-config.md)")
    return rows


def _table_rows(table: Path) -> list[ClipRow]:
    try:
        with table.open(newline="", encoding="utf-8") as handle:
            lines = list(csv.reader(handle))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise SpineStudyError(f"{table}: cannot read the clip table: {err}") from None
    header = [name.strip() for name in lines[0]] if lines else []
    if header[:3] != list(COLUMNS) or any(name not in OPTIONAL_COLUMNS for name in header[3:]):
        raise SpineStudyError(f"{table}: the header must be condition,gait,file[,cot], not {','.join(header)!r}")
    rows: list[ClipRow] = []
    seen: dict[SourceKey, str] = {}
    for number, line in enumerate(lines[1:], start=2):
        if not any(cell.strip() for cell in line):
            continue
        where = f"{table} line {number}"
        if len(line) != len(header):
            raise SpineStudyError(f"{where}: {len(line)} fields, the header names {len(header)}")
        cells = dict(zip(header, (cell.strip() for cell in line), strict=True))
        empty = [name for name in COLUMNS if not cells[name]]
        if empty:
            raise SpineStudyError(f"{where}: {', '.join(empty)} is empty")
        key = (cells["gait"], cells["condition"])
        if key in seen:
            raise SpineStudyError(f"{where}: {key[1]} in {key[0]} is listed twice (also {seen[key]})")
        seen[key] = f"line {number}"
        rows.append(ClipRow(cells["condition"], cells["gait"], table.parent / cells["file"], _cot(cells, where), where))
    if not rows:
        raise SpineStudyError(f"{table}: lists no clips")
    return rows


def _cot(cells: Mapping[str, str], where: str) -> float | None:
    text = cells.get("cot", "")
    if not text:
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value <= 0:
        raise SpineStudyError(f"{where}: cot must be a positive number (the clip's cost of transport), not {text!r}")
    return value


def matched_rows(study: Study, rows: Sequence[ClipRow], listing: Path) -> dict[SourceKey, ClipRow]:
    """The row of every (gait, condition) the study names; a condition or gait without a clip, or a clip that
    nothing in the study shows, is an error."""
    conditions = (study.baseline, *study.strategies)
    for row in rows:
        if row.gait not in study.gaits or row.condition not in conditions:
            what = f"gait {row.gait!r}" if row.gait not in study.gaits else f"condition {row.condition!r}"
            raise SpineStudyError(
                f"{row.where}: {row.path.name} is of {what}, which the study does not show "
                f"(its gaits: {', '.join(study.gaits)}; its conditions: {', '.join(conditions)}); "
                "remove the clip or name it in the study file"
            )
    found = {(row.gait, row.condition): row for row in rows}
    for gait in study.gaits:
        for condition in conditions:
            if (gait, condition) not in found:
                raise SpineStudyError(
                    f"{listing}: no clip of {condition} in {gait}; the study shows every condition "
                    "([study] baseline and strategies) in every gait of [gaits]"
                )
    return {key: found[key] for key in ((gait, c) for gait in study.gaits for c in conditions)}


def probe_clip(row: ClipRow, duration_s: float) -> SourceClip:
    """The clip's stream, read from its header and packets (no decoding); an unreadable file, one without
    video, without a frame rate or shorter than `duration_s` is an error naming it."""
    path = row.path
    if not path.is_file():
        raise SpineStudyError(f"{path}: no such clip ({row.where})")
    try:
        with av.open(str(path)) as container:
            if not container.streams.video:
                raise SpineStudyError(f"{path}: has no video stream ({row.where})")
            stream = container.streams.video[0]
            rate = stream.average_rate or stream.guessed_rate
            times = [packet.pts for packet in container.demux(stream) if packet.pts is not None]
            audio = bool(container.streams.audio)
            width, height, base = stream.codec_context.width, stream.codec_context.height, stream.time_base
    except av.error.FFmpegError as err:
        raise SpineStudyError(f"{path}: not a readable video ({err.strerror or err}; {row.where})") from None
    if not rate or not times or base is None:
        raise SpineStudyError(f"{path}: does not say its frame rate or holds no frames ({row.where})")
    fps = Fraction(rate)
    length = float((max(times) - min(times)) * base + 1 / fps)
    if length < duration_s - 0.5 / float(fps):
        raise SpineStudyError(
            f"{path}: {length:.2f} s long, shorter than the study's [study] duration_s = {duration_s:g} ({row.where})"
        )
    return SourceClip(row.condition, row.gait, path, file_sha256(path), row.cot, width, height, fps, length, audio)


def check_source_clips(
    study: Study, folder: Path, say: Callable[[str], object] = log.info
) -> dict[SourceKey, SourceClip]:
    """Every clip of the study, checked before anything is built; `say` is told of each audio track stripped."""
    if study.survey.attention.count and study.survey.attention.kind == "trap":
        raise SpineStudyError(
            f'{folder}: [survey.attention] kind = "trap" needs trap clips of a fallen robot, which outside clips '
            'do not have; set kind = "instructed" or "auto" (instructed checks on the practice clip)'
        )
    listing = folder / CLIP_TABLE if (folder / CLIP_TABLE).is_file() else folder
    rows = matched_rows(study, read_clip_table(folder), listing)
    clips = {key: probe_clip(row, study.duration_s) for key, row in rows.items()}
    for gait in study.gaits:
        first, *others = [clip for (clip_gait, _), clip in clips.items() if clip_gait == gait]
        for clip in others:
            for what, mine, theirs in (
                ("frame rate", f"{float(clip.fps):g} fps", f"{float(first.fps):g} fps"),
                ("size", f"{clip.width}x{clip.height}", f"{first.width}x{first.height}"),
            ):
                if mine != theirs:
                    raise SpineStudyError(
                        f"{clip.path}: {mine}, but {first.path.name} of the same gait ({gait}) is {theirs}: "
                        f"film every clip of a gait at one {what}, so that no panel is resampled unlike its neighbours"
                    )
    for clip in clips.values():
        if clip.audio:
            say(f"{clip.path}: its audio track is stripped (participants see the video only)")
    return clips


@dataclass(frozen=True)
class ClipPanel:
    """An outside clip as a panel to draw once, as a simulated run's shot is (render/stimuli.py)."""

    key: str
    clip: SourceClip
    frames: int

    def job(
        self, settings: RenderSettings, camera: CameraSettings, store: PanelStore
    ) -> tuple[Callable[..., Any], tuple[Any, ...]]:
        """The worker's job that draws it into `store` (no camera: the clip was filmed)."""
        return film_panel, (self.clip, settings.fps, store)

    def review(self) -> PanelReview:
        clip = self.clip
        return PanelReview(
            strategy=clip.condition,
            cot=clip.cot,
            spine_amplitude_deg={},
            stability="not known: filmed outside this project",
            fit=f"the whole of {clip.path.name} ({clip.width}x{clip.height} at {float(clip.fps):g} fps) "
            "scaled to cover the panel and cropped to its centre",
            legibility="not measured: no run or camera to measure it from",
            source=f"{clip.path.name}, SHA-256 {clip.sha256[:16]}…",
        )


def fitted(rgb: np.ndarray, width: int, height: int) -> np.ndarray:
    """An RGB frame scaled to cover width x height and cropped to its centre."""
    rows, columns = rgb.shape[:2]
    scale = max(width / columns, height / rows)
    size = (max(width, round(columns * scale)), max(height, round(rows * scale)))
    if size != (columns, rows):
        rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    left, top = (size[0] - width) // 2, (size[1] - height) // 2
    return np.ascontiguousarray(rgb[top : top + height, left : left + width])


def sampled_frames(clip: SourceClip, count: int, fps: int) -> Iterator[av.VideoFrame]:
    """`count` frames of the clip at t = k / fps from its first frame: the frame on screen at each time."""
    with av.open(str(clip.path)) as container:
        stream = container.streams.video[0]
        shown: av.VideoFrame | None = None
        start, index = 0.0, 0
        for frame in container.decode(stream):
            if frame.pts is None:
                continue
            if shown is None:
                start = frame.time
            while shown is not None and index < count and start + index / fps < frame.time - 1e-6:
                yield shown
                index += 1
            if index >= count:
                return
            shown = frame
        while shown is not None and index < count:  # the last frame, within the checked length
            yield shown
            index += 1


def film_panel(clip: SourceClip, fps: int, store: PanelStore) -> PanelStore:
    """A worker's job: the clip's panel into `store.path` (atomically), as render_panel draws a run's."""

    def write(partial: Path) -> None:
        written = 0
        with partial.open("wb") as handle:
            for frame in sampled_frames(clip, store.frames, fps):
                for plane in i420_planes(fitted(frame.to_ndarray(format="rgb24"), store.width, store.height)):
                    handle.write(plane.tobytes())
                written += 1
        if written != store.frames:
            raise SpineStudyError(f"{clip.path}: decoded {written} frames, {store.frames} needed")

    store.path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(store.path, write)
    return store
