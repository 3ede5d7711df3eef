"""The single-panel clips: each strategy's robot alone, for the questionnaires asked per strategy (Godspeed).

A solo clip shows one run's panel exactly as the triads show it (the same
run, the gait's shared camera path, the same crop), so a participant rates
the robot they compared. They are made only when the study asks a block per
strategy, one per strategy (the baseline first) in each such block's gait.
"""

from __future__ import annotations

from dataclasses import dataclass

from spinestudy.questionnaires import strategy_blocks
from spinestudy.study import Study

SOLO = "solo"  # the manifest's triad of every single-panel clip


@dataclass(frozen=True)
class SoloClip:
    clip_id: str
    gait: str
    strategy: str


def solo_clips(study: Study) -> list[SoloClip]:
    """The single-panel clips the study's per-strategy blocks show, gaits in the study's order."""
    wanted = {study.solo_gait(name) for name in strategy_blocks(study.survey.questionnaires)}
    return [
        SoloClip(solo_clip_id(gait, strategy), gait, strategy)
        for gait in study.gaits
        if gait in wanted
        for strategy in (study.baseline, *study.strategies)
    ]


def solo_clip_id(gait: str, strategy: str) -> str:
    return f"{SOLO}-{gait}-{strategy}"
