"""The stimulus manifest (docs/stimulus-manifest.md): render writes it, the survey and the analysis read it.

`ManifestFile` is the file's one schema: render builds it and writes its JSON, the readers validate
the JSON against it. `load_manifest` then gives the survey and the analysis what they show: clips
with their files resolved, refusing at start-up a manifest that would make the survey show the
wrong thing (missing files, a triad without all its variants) instead of failing mid-study.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from spinestudy.config import describe
from spinestudy.constants import PANELS
from spinestudy.errors import SpineStudyError

CLIP_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+:-]{0,199}")  # the survey's ClipId input (survey_app.inputs)


MANIFEST_FILE = "manifest.json"  # in the stimuli folder
SCHEMA = 2  # what render writes; a schema 1 manifest (WebM only) still reads
MIME_TYPES = {"webm": "video/webm", "mp4": "video/mp4"}


class ManifestModel(BaseModel):
    """Base of the manifest's parts: frozen; a field a newer writer adds is ignored by an older reader."""

    model_config = ConfigDict(extra="ignore", frozen=True)


class FileEntry(ManifestModel):
    """One format of a clip: its file, relative to the manifest's folder."""

    file: str
    sha256: str | None = None
    codec: str | None = None  # as a decoder reports it: vp9, h264


class PanelSource(ManifestModel):
    """An outside clip a panel was made from (`"source": "clips"`), as it was read."""

    file: str
    sha256: str
    width: int
    height: int
    fps: float
    duration_s: float
    cot: float | None


class PixelRange(ManifestModel):
    min: float
    median: float
    max: float


class SpinePixels(ManifestModel):
    head: float
    hips: float


class Visibility(ManifestModel):
    """What a participant can see of one panel's robot (render/legibility.py)."""

    robot_px: PixelRange
    spine_px: SpinePixels


class ClipEntry(ManifestModel):
    """One clip: what it shows, its files and size, and where its panels came from."""

    clip_id: str
    gait: str
    triad: str
    variant: int
    panels: tuple[str, ...]  # three, left to right; a single-robot clip's one
    file: str  # in the first of the manifest's formats (schema 1: the WebM)
    sha256: str | None = None
    files: dict[str, FileEntry] | None = None  # every format (schema 2)
    duration_s: float
    frames: int | None = None
    start_s: float | None = None
    width: int
    height: int
    fps: int | None = None
    render: dict[str, Any] | None = None  # the study's [render] settings it was drawn with
    sheet: str | None = None
    broken_panel: str | None = None  # an attention-check trap: L, M or R
    runs: tuple[str, ...] | None = None  # a simulated clip's run directories, left to right
    sources: tuple[PanelSource, ...] | None = None  # an outside clip's sources, left to right
    checks: dict[str, bool | float] | None = None
    visibility: tuple[Visibility | None, ...] | None = None  # None for a trap's broken panel

    @field_validator("clip_id")
    @classmethod
    def _in_urls(cls, clip_id: str) -> str:
        if not CLIP_ID.fullmatch(clip_id):
            raise ValueError(f"{clip_id!r} must be letters, digits and _ . + : - (it appears in URLs)")
        return clip_id

    def formats(self) -> dict[str, FileEntry]:
        """Every format listed; a schema 1 clip's one file by its suffix."""
        return self.files or {Path(self.file).suffix.lstrip("."): FileEntry(file=self.file, sha256=self.sha256)}


class ManifestFile(ManifestModel):
    """The whole `manifest.json`; the fields the survey and the analysis do not read may be absent."""

    schema_: int = Field(SCHEMA, alias="schema")
    source: Literal["simulation", "clips"] = "simulation"
    study: str
    seed: int | None = None
    baseline: str
    strategies: tuple[str, ...] = ()
    variants: int
    formats: tuple[str, ...] = ()
    render: dict[str, Any] = {}  # the study's [render] settings (and the camera, for simulated runs)
    review: str | None = None
    practice: ClipEntry
    clips: tuple[ClipEntry, ...]
    attention: tuple[ClipEntry, ...] = ()  # trap triads for attention checks
    solo: tuple[ClipEntry, ...] = ()  # single-robot clips of the per-strategy questionnaires

    model_config = ConfigDict(extra="ignore", frozen=True, populate_by_name=True)  # `schema` is BaseModel's

    @model_validator(mode="after")
    def _shows_one_design(self) -> ManifestFile:
        if not self.clips:
            raise ValueError("lists no clips")
        ids = [clip.clip_id for clip in self.clips]
        if len(set(ids)) != len(ids):
            raise ValueError("clip_id values are not unique")
        for triad in sorted({clip.triad for clip in self.clips}):
            seen = sorted(clip.variant for clip in self.clips if clip.triad == triad)
            if seen != list(range(self.variants)):
                raise ValueError(f"triad {triad!r} has variants {seen}, expected 0..{self.variants - 1}")
        for shown, panels in (((self.practice, *self.clips, *self.attention), 3), (self.solo, 1)):
            for clip in shown:
                if len(clip.panels) != panels:
                    raise ValueError(f"clip {clip.clip_id!r} must have {panels} panel(s), has {len(clip.panels)}")
        if any(trap.broken_panel not in PANELS for trap in self.attention):
            raise ValueError("every attention clip needs broken_panel L, M or R")
        traps = {trap.clip_id for trap in self.attention}
        if traps & {*ids, self.practice.clip_id}:
            raise ValueError("attention clip ids must differ from the other clip ids")
        if {clip.clip_id for clip in self.solo} & {*ids, *traps, self.practice.clip_id}:
            raise ValueError("single-robot clip ids must differ from the other clip ids")
        return self

    def to_json(self) -> dict[str, Any]:
        """The file's JSON object, in the documented field order; fields the writer left out stay out."""
        return self.model_dump(mode="json", by_alias=True, exclude_unset=True)


def read_manifest(stimuli_dir: Path) -> ManifestFile:
    """`manifest.json` in `stimuli_dir`, validated; every problem is one line naming the field."""
    path = Path(stimuli_dir).resolve() / MANIFEST_FILE
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SpineStudyError(
            f"no stimulus manifest at {path}; run `spinestudy stimuli` or pass --stimuli DIR"
        ) from None
    except json.JSONDecodeError as err:
        raise SpineStudyError(f"{path}: not valid JSON: {err}") from None
    if not isinstance(raw, dict):
        raise SpineStudyError(f"{path}: malformed manifest: a JSON object expected, got {type(raw).__name__}")
    try:
        return ManifestFile.model_validate(raw)
    except ValidationError as err:
        raise SpineStudyError(f"{path}: malformed manifest: {describe(err)}") from None


@dataclass(frozen=True)
class Source:
    """One file of a clip: schema 2 lists a WebM and an H.264 MP4 per clip, schema 1 the WebM alone."""

    format: str  # webm, mp4
    path: Path
    sha256: str | None


@dataclass(frozen=True)
class Clip:
    clip_id: str
    gait: str
    triad: str
    variant: int
    panels: tuple[str, ...]  # three, left to right; a single-robot clip's one
    path: Path
    duration_s: float
    width: int
    height: int
    sha256: str | None = None  # of the file, as render wrote it
    sources: tuple[Source, ...] = ()  # every format, the manifest's first (`file`) first
    broken_panel: str | None = None  # an attention-check trap: the panel whose robot has fallen or lies still


@dataclass(frozen=True)
class Manifest:
    study: str
    baseline: str
    variants: int
    practice: Clip
    clips: tuple[Clip, ...]
    attention: tuple[Clip, ...] = ()  # trap triads for attention checks (optional)
    solo: tuple[Clip, ...] = ()  # single-robot clips of the per-strategy questionnaires (optional)

    def solo_clip(self, gait: str, strategy: str) -> Clip | None:
        return next((clip for clip in self.solo if clip.gait == gait and clip.panels == (strategy,)), None)

    def clips_for_variant(self, variant: int) -> list[Clip]:
        return [clip for clip in self.clips if clip.variant == variant]


def load_manifest(stimuli_dir: Path) -> Manifest:
    """Read `manifest.json` in `stimuli_dir` with every clip's files resolved and present."""
    root = Path(stimuli_dir).resolve()  # clip paths absolute, as the database stores them relative to this folder
    raw = read_manifest(root)
    return Manifest(
        study=raw.study,
        baseline=raw.baseline,
        variants=raw.variants,
        practice=_clip(raw.practice, root),
        clips=tuple(_clip(entry, root) for entry in raw.clips),
        attention=tuple(_clip(entry, root) for entry in raw.attention),
        solo=tuple(_clip(entry, root) for entry in raw.solo),
    )


def _clip(entry: ClipEntry, root: Path) -> Clip:
    sources = tuple(
        Source(name, root / listed.file, listed.sha256 or None)
        for name, listed in entry.formats().items()
        if name in MIME_TYPES
    )
    if not sources:
        raise SpineStudyError(f"{root / MANIFEST_FILE}: clip {entry.clip_id!r} has no WebM or MP4 file")
    path = root / entry.file
    for source in (path, *(source.path for source in sources)):
        if not source.is_file():
            raise SpineStudyError(f"clip file missing: {source}")
    return Clip(
        clip_id=entry.clip_id,
        gait=entry.gait,
        triad=entry.triad,
        variant=entry.variant,
        panels=entry.panels,
        path=path,
        duration_s=entry.duration_s,
        width=entry.width,
        height=entry.height,
        sha256=entry.sha256 or None,
        sources=sources,
        broken_panel=entry.broken_panel,
    )
