"""The stimulus manifest (docs/stimulus-manifest.md): render writes it, the survey and the analysis read it.

Only the fields the readers need are kept; a manifest that would make the
survey show the wrong thing (missing files, a triad without all its variants)
is refused at start-up instead of failing mid-study.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spinestudy.constants import PANELS
from spinestudy.errors import SpineStudyError

CLIP_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+:-]{0,199}")  # the survey's ClipId input (survey_app.inputs)


MANIFEST_FILE = "manifest.json"  # in the stimuli folder
SCHEMA = 2  # what render writes; a schema 1 manifest (WebM only) still reads
MIME_TYPES = {"webm": "video/webm", "mp4": "video/mp4"}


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
    """Read `manifest.json` in `stimuli_dir`; every problem names the field."""
    path = (
        Path(stimuli_dir).resolve() / MANIFEST_FILE
    )  # clip paths absolute, as the database stores them relative to the resolved folder
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SpineStudyError(
            f"no stimulus manifest at {path}; run `spinestudy stimuli` or pass --stimuli DIR"
        ) from None
    except json.JSONDecodeError as err:
        raise SpineStudyError(f"{path}: not valid JSON: {err}") from None
    try:
        return _parse(raw, path.parent)
    except (KeyError, TypeError, ValueError) as err:
        raise SpineStudyError(f"{path}: malformed manifest: {err!r}") from None


def _parse(raw: dict[str, Any], root: Path) -> Manifest:
    variants = int(raw["variants"])
    clips = tuple(_clip(body, root) for body in raw["clips"])
    if not clips:
        raise SpineStudyError(f"{root / 'manifest.json'}: lists no clips")
    ids = [clip.clip_id for clip in clips]
    if len(set(ids)) != len(ids):
        raise SpineStudyError(f"{root / 'manifest.json'}: clip_id values are not unique")
    triads = {clip.triad for clip in clips}
    for triad in sorted(triads):
        seen = sorted(clip.variant for clip in clips if clip.triad == triad)
        if seen != list(range(variants)):
            raise SpineStudyError(
                f"{root / 'manifest.json'}: triad {triad!r} has variants {seen}, expected 0..{variants - 1}"
            )
    traps = tuple(_clip(body, root) for body in raw.get("attention", ()))
    if any(trap.broken_panel not in PANELS for trap in traps):
        raise SpineStudyError(f"{root / 'manifest.json'}: every attention clip needs broken_panel L, M or R")
    if {trap.clip_id for trap in traps} & {*ids, str(raw["practice"]["clip_id"])}:
        raise SpineStudyError(f"{root / 'manifest.json'}: attention clip ids must differ from the other clip ids")
    solo = tuple(_clip(body, root, panels=1) for body in raw.get("solo", ()))
    if {clip.clip_id for clip in solo} & {*ids, *(trap.clip_id for trap in traps), str(raw["practice"]["clip_id"])}:
        raise SpineStudyError(f"{root / 'manifest.json'}: single-robot clip ids must differ from the other clip ids")
    return Manifest(
        study=str(raw["study"]),
        baseline=str(raw["baseline"]),
        variants=variants,
        practice=_clip(raw["practice"], root),
        clips=clips,
        attention=traps,
        solo=solo,
    )


def _clip(body: dict[str, Any], root: Path, panels: int = 3) -> Clip:
    if not CLIP_ID.fullmatch(str(body["clip_id"])):
        raise ValueError(f"clip_id {body['clip_id']!r} must be letters, digits and _ . + : - (it appears in URLs)")
    shown = tuple(str(p) for p in body["panels"])
    if len(shown) != panels:
        raise ValueError(f"clip {body.get('clip_id')!r} must have {panels} panel(s), has {len(shown)}")
    path = root / str(body["file"])
    files = body.get("files") or {
        Path(str(body["file"])).suffix.lstrip("."): {"file": body["file"], "sha256": body.get("sha256")}
    }
    sources = tuple(
        Source(str(name), root / str(entry["file"]), str(entry["sha256"]) if entry.get("sha256") else None)
        for name, entry in files.items()
        if name in MIME_TYPES
    )
    for source in (path, *(source.path for source in sources)):
        if not source.is_file():
            raise SpineStudyError(f"clip file missing: {source}")
    if not sources:
        raise ValueError(f"clip {body.get('clip_id')!r} has no WebM or MP4 file")
    return Clip(
        clip_id=str(body["clip_id"]),
        gait=str(body["gait"]),
        triad=str(body["triad"]),
        variant=int(body["variant"]),
        panels=shown,
        path=path,
        duration_s=float(body["duration_s"]),
        width=int(body["width"]),
        height=int(body["height"]),
        sha256=str(body["sha256"]) if body.get("sha256") else None,
        sources=sources,
        broken_panel=str(body["broken_panel"]) if "broken_panel" in body else None,
    )
