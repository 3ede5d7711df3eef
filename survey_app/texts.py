"""The participant-facing texts filled from the design, so that they cannot disagree with it.

The consent text may say `{videos}` (every video of the sequence, attention
checks included, as "Video N of M" counts them), `{checks}` (the attention
checks among them) and `{minutes}` (the longest variant's clips as measured
in the manifest, the practice included, plus the time to answer each, plus
the questionnaires: each page's items, and for a block asked per strategy
each robot's single clip too). The instructions and the trial page's "about
N min left" use the same numbers.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

from contracts.manifest import Manifest
from spinestudy.study import Study
from survey_app.attention import resolve_kind

ANSWER_OVERHEAD_S = 15.0  # time per video besides watching it: answering, loading the next
ITEM_S = 6.0  # time to answer one questionnaire item (a Godspeed pair of poles, a choice, a number)


@dataclass(frozen=True)
class DesignNumbers:
    videos: int
    checks: int
    minutes: int


def design_numbers(study: Study, manifest: Manifest) -> DesignNumbers:
    settings = study.survey.attention
    kind = resolve_kind(settings, len(manifest.attention))
    checks = 0 if kind is None else settings.count
    traps = [clip.duration_s for clip in manifest.attention]
    check_s = sum(traps) / len(traps) if kind == "trap" else manifest.practice.duration_s  # instructed: the practice
    longest_s, videos = 0.0, 0
    for variant in range(manifest.variants):
        clips = manifest.clips_for_variant(variant)
        seconds = manifest.practice.duration_s + sum(c.duration_s for c in clips) + checks * check_s
        seconds += (len(clips) + checks + 1) * ANSWER_OVERHEAD_S
        longest_s, videos = max(longest_s, seconds), max(videos, len(clips) + checks)
    longest_s += questionnaire_s(study, manifest)
    return DesignNumbers(videos, checks, max(1, math.ceil(longest_s / 60)))


def questionnaire_s(study: Study, manifest: Manifest) -> float:
    """The questionnaires' time: each page of items before and after the trials, and each robot filmed alone
    for a block asked per strategy, its clip watched and loaded too."""
    gait = study.rated_gait()
    alone = [clip.duration_s for clip in manifest.solo if clip.gait == gait] if gait is not None else []
    watching = sum(duration + ANSWER_OVERHEAD_S for duration in alone)
    return pages_s(study, "before", 0) + pages_s(study, "after", len(alone)) + watching


def pages_s(study: Study, when: str, robots: int) -> float:
    """The items' time of the questionnaire pages asked `when` ("before" or "after" the trials), a block
    asked per strategy (after the trials) once for each of `robots` still to rate."""
    total = 0.0
    for block in study.survey.questionnaires.values():
        if not block.enabled:
            continue
        items_s = len(block.items) * ITEM_S
        if block.per_strategy:
            total += items_s * robots if when == "after" else 0.0
        elif block.placement in (when, "both"):
            total += items_s
    return total


def consent_text(study: Study, numbers: DesignNumbers) -> str:
    """The exact consent text participants are shown."""
    return study.survey.consent_text.strip().format(
        videos=numbers.videos, checks=numbers.checks, minutes=numbers.minutes
    )


def text_sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
