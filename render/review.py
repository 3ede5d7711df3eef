"""The researcher's review page: every triad on one page, to look at before fielding the study.

One row per triad (and the practice clip, and each attention-check trap): its contact sheet (frames at 0, 2.5,
5, 7.5 and 10 s), its strategies with their cost of transport, spine amplitude
and stability, the stimulus checks, and the clip itself, playable in both formats.
Written with Jinja2 (render/templates/review.html); paths are relative to the page.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from jinja2 import Environment, PackageLoader, select_autoescape

from contracts.manifest import MIME_TYPES, ClipEntry
from render.panels import SHEET_TIMES_S
from render.playback import Motion
from sim.control.model import ACTUATED, SPINE_JOINTS
from spinestudy.files import write_atomic
from spinestudy.study import Study


@dataclass(frozen=True)
class PanelReview:
    strategy: str
    cot: float | None
    spine_amplitude_deg: dict[str, float]  # joint -> half the peak-to-peak angle over the steady window
    stability: str
    fit: str
    legibility: str  # the robot's projected length and the spine's visible motion, in px
    source: str = ""  # an outside clip's file and SHA-256; empty for a simulated run


@dataclass
class TriadReview:
    triad: str
    gait: str
    panels: list[PanelReview]
    variants: list[ClipEntry] = field(default_factory=list)  # manifest entries, variant 0 first
    broken: str | None = None  # an attention-check trap: its broken panel (L, M or R), exempt from the checks


def spine_amplitude_deg(motion: Motion, steady_start: float | None) -> dict[str, float]:
    """Half the peak-to-peak angle of each spine joint from steady_start on (the whole run if None)."""
    keep = motion.t >= (steady_start if steady_start is not None else -math.inf)
    if not keep.any():
        keep[:] = True
    columns = [ACTUATED.index(name) for name in SPINE_JOINTS]
    q = motion.q[keep][:, columns]
    return {name: float(np.degrees(np.ptp(q[:, i]) / 2.0)) for i, name in enumerate(SPINE_JOINTS)}


def write_review(path: Path, study: Study, rows: list[TriadReview], out: Path) -> Path:
    environment = Environment(loader=PackageLoader("render"), autoescape=select_autoescape(["html"]))
    relative = os.path.relpath(out, path.parent)
    html = environment.get_template("review.html").render(
        study=study, rows=rows, root=Path(relative).as_posix(), times=SHEET_TIMES_S, mime=MIME_TYPES, spine=SPINE_JOINTS
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, lambda partial: partial.write_text(html, encoding="utf-8"))
    return path
