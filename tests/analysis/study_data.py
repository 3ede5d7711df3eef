"""An ESTER-shaped stimulus folder and the true utilities the recovery test must find."""

from __future__ import annotations

import json
from itertools import combinations
from pathlib import Path
from typing import Any

BASELINE = "fixed"
STRATEGIES = ("stiffness", "foot", "time-real", "time-opt")
GAITS = ("walk", "trot", "turn")


def make_clips(
    gaits: tuple[str, ...] = GAITS, strategies: tuple[str, ...] = STRATEGIES, variants: int = 3
) -> list[dict[str, Any]]:
    """Manifest clips: every pair of strategies with the baseline, panel order rotated per variant."""
    clips = []
    for gait in gaits:
        for a, b in combinations(sorted(strategies), 2):
            for v in range(variants):
                base = [a, BASELINE, b]
                panels = base[v % 3 :] + base[: v % 3]
                clips.append(
                    {
                        "clip_id": f"{gait}-{a}-{b}-v{v}",
                        "gait": gait,
                        "triad": f"{gait}:{a}+{b}",
                        "variant": v,
                        "panels": panels,
                        "file": f"clips/{gait}-{a}-{b}-v{v}.webm",
                        "duration_s": 10.0,
                        "width": 768,
                        "height": 480,
                    }
                )
    return clips


def write_stimuli(root: Path, clips: list[dict[str, Any]], variants: int = 3) -> Path:
    """A stimuli folder the survey's manifest loader accepts: manifest.json and (empty) clip files."""
    practice = {**clips[0], "clip_id": "practice", "triad": "practice", "variant": 0, "file": "clips/practice.webm"}
    for clip in [*clips, practice]:
        (root / clip["file"]).parent.mkdir(parents=True, exist_ok=True)
        (root / clip["file"]).write_bytes(b"")
    manifest = {
        "schema": 1,
        "study": "ester-naturalness",
        "seed": 1,
        "baseline": BASELINE,
        "strategies": list(STRATEGIES),
        "variants": variants,
        "clips": clips,
        "practice": practice,
    }
    (root / "manifest.json").write_text(json.dumps(manifest), encoding="utf-8")
    return root


# utilities per gait; the truth the recovery test must find (noise 1: already on the PL scale)
TRUE_UTILITIES = {
    "walk": {"fixed": 0.0, "time-opt": 1.0, "foot": 0.5, "time-real": -0.4, "stiffness": -0.9},
    "trot": {"fixed": 0.0, "stiffness": 0.9, "foot": 0.4, "time-opt": -0.3, "time-real": -1.0},
    "turn": {"fixed": 0.0, "time-opt": 0.8, "foot": 0.3, "stiffness": -0.5, "time-real": -1.2},
}
