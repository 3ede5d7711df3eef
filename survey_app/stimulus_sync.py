"""The stimuli a database serves: created from the manifest once, and guarded against a changed manifest.

Stored answers name clips by id, so a manifest that shows something else under
an id the database knows would silently relabel them: `sync_stimuli` refuses
it, `migrate_manifest` adopts only re-encoded or moved files.

Besides the manifest's practice clip and trials, a database may hold
attention-check stimuli: the manifest's trap triads, and instructed-response
items (`attention-instructed-N`, showing the practice clip with an instruction).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from contracts.manifest import Clip, Manifest
from spinestudy.errors import SpineStudyError
from survey_app.models import Stimulus, Study

MEANING = (
    "gait",
    "triad",
    "variant",
    "panels",
    "is_practice",
    "is_attention",
    "attention_panel",
    "is_solo",
)  # what an answer is about
MEDIA = ("file", "sha256", "sources", "duration_s")  # how it is shown; migrate-manifest may change these
INSTRUCTED = "attention-instructed"  # triad of the instructed-response items


class ManifestChanged(SpineStudyError):
    """The manifest shows something else under clip ids the database already has."""


@dataclass(frozen=True)
class Listed:
    """A stimulus row as the manifest (and the number of instructed items) says it should be."""

    clip: Clip
    clip_id: str
    role: str  # practice, trial, attention, solo


def listed(manifest: Manifest, instructed: int) -> dict[str, Listed]:
    rows = [Listed(manifest.practice, manifest.practice.clip_id, "practice")]
    rows += [Listed(clip, clip.clip_id, "trial") for clip in manifest.clips]
    rows += [Listed(clip, clip.clip_id, "attention") for clip in manifest.attention]
    rows += [Listed(manifest.practice, f"{INSTRUCTED}-{n}", "attention") for n in range(1, instructed + 1)]
    rows += [Listed(clip, clip.clip_id, "solo") for clip in manifest.solo]
    return {row.clip_id: row for row in rows}


def sync_stimuli(
    session: Session, manifest: Manifest, stimuli_dir: Path, database: str = "the database", instructed: int = 0
) -> Study:
    """Create the study and the stimulus rows the database lacks; refuse a manifest that changed existing clips."""
    study = session.scalar(select(Study).where(Study.name == manifest.study))
    if study is None:
        study = Study(name=manifest.study, baseline=manifest.baseline, variants=manifest.variants)
        session.add(study)
        session.flush()
    changes = manifest_changes(session, study, manifest, stimuli_dir, instructed)
    if changes:
        shown = "; ".join(changes[:3]) + (f"; and {len(changes) - 3} more" if len(changes) > 3 else "")
        raise ManifestChanged(
            f"{stimuli_dir / 'manifest.json'} differs from the stimuli recorded in {database} ({shown}): "
            "use a new database for new stimuli, or, if only the video files were re-encoded or moved, "
            f"run `spinestudy survey migrate-manifest --db URL --stimuli {stimuli_dir}`"
        )
    known = set(session.scalars(select(Stimulus.clip_id).where(Stimulus.study_id == study.id)))
    for clip_id, row in listed(manifest, instructed).items():
        if clip_id not in known:
            session.add(_stimulus(study, row, stimuli_dir))
    return study


def manifest_changes(
    session: Session,
    study: Study,
    manifest: Manifest,
    stimuli_dir: Path,
    instructed: int = 0,
    fields: Sequence[str] = (*MEANING, *MEDIA),
) -> list[str]:
    """What the manifest changes in `fields` of the stored stimuli (and the study), one phrase each."""
    changes = [
        f"study {name} {getattr(study, name)!r} -> {getattr(manifest, name)!r}"
        for name in ("baseline", "variants")
        if getattr(study, name) != getattr(manifest, name)
    ]
    stored = {row.clip_id: row for row in session.scalars(select(Stimulus).where(Stimulus.study_id == study.id))}
    wanted = listed(manifest, max(instructed, sum(clip_id.startswith(INSTRUCTED) for clip_id in stored)))
    for clip_id, row in sorted(stored.items()):
        if clip_id not in wanted:
            changes.append(f"clip {clip_id} is no longer listed")
            continue
        new = _stimulus(study, wanted[clip_id], stimuli_dir)
        for name in fields:
            old_value, new_value = getattr(row, name), getattr(new, name)
            if name in ("sha256", "sources") and old_value is None:
                continue  # recorded before hashes and formats were kept: adopted by migrate-manifest
            if old_value != new_value:
                changes.append(f"clip {clip_id} {name} {_short(old_value)} -> {_short(new_value)}")
    return changes


def _short(value: object) -> str:
    shown = repr(value)
    return shown if len(shown) <= 80 else shown[:77] + "..."


def migrate_manifest(session: Session, manifest: Manifest, stimuli_dir: Path, instructed: int = 0) -> list[str]:
    """Adopt re-encoded or moved files for the same clips; refuse any change to what a clip shows.

    Returns the media changes made (the caller commits). New clips are added
    as `sync_stimuli` would add them.
    """
    study = session.scalar(select(Study).where(Study.name == manifest.study))
    if study is None:
        raise ManifestChanged(f"study {manifest.study!r} is not in the database; nothing to migrate")
    meaning = manifest_changes(session, study, manifest, stimuli_dir, instructed, MEANING)
    if meaning:
        raise ManifestChanged(
            f"{stimuli_dir / 'manifest.json'} changes what stored clips show ({'; '.join(meaning[:3])}): "
            "answers already given would be mislabelled, so these stimuli need a new database"
        )
    changes = manifest_changes(session, study, manifest, stimuli_dir, instructed, MEDIA)
    stored = list(session.scalars(select(Stimulus).where(Stimulus.study_id == study.id)))
    wanted = listed(manifest, max(instructed, sum(row.clip_id.startswith(INSTRUCTED) for row in stored)))
    for row in stored:
        new = _stimulus(study, wanted[row.clip_id], stimuli_dir)
        for name in MEDIA:
            setattr(row, name, getattr(new, name))
    session.flush()
    sync_stimuli(session, manifest, stimuli_dir, instructed=instructed)
    return changes


def _stimulus(study: Study, row: Listed, stimuli_dir: Path) -> Stimulus:
    clip = row.clip
    instructed = row.clip_id.startswith(INSTRUCTED)
    sources = {s.format: {"file": str(s.path.relative_to(stimuli_dir)), "sha256": s.sha256 or ""} for s in clip.sources}
    return Stimulus(
        study_id=study.id,
        clip_id=row.clip_id,
        gait=clip.gait,
        triad=INSTRUCTED if instructed else clip.triad,
        variant=clip.variant,
        panels="|".join(clip.panels),
        file=str(clip.path.relative_to(stimuli_dir)),
        sha256=clip.sha256,
        sources=json.dumps(sources, sort_keys=False),
        duration_s=clip.duration_s,
        is_practice=row.role == "practice",
        is_attention=row.role == "attention",
        attention_panel=None if instructed else clip.broken_panel,
        is_solo=row.role == "solo",
    )
