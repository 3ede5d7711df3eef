"""Attention checks (trap trials, ITU-T P.910 style), free of Flask and SQLAlchemy.

Two kinds of item, both answered on the ordinary trial page:

- a *trap*: a triad from the manifest in which one robot has plainly fallen or
  lies still (`broken_panel`); the instruction asks to pick it as the least
  natural, so it passes when `least_natural` is that panel;
- an *instructed-response* item: the practice clip with the instruction to
  give three named answers (a random ordering of Left, Middle, Right for the
  three questions); it passes when all three match.

An item's `expected` answer is the trap's broken panel, or the three
instructed panels in question order (most, least, interact).
"""

from __future__ import annotations

from spinestudy.errors import SpineStudyError
from spinestudy.study import AttentionChecks

PANEL_NAMES = {"L": "Left", "M": "Middle", "R": "Right"}


def resolve_kind(settings: AttentionChecks, traps: int) -> str | None:
    """Which items this study uses: "trap", "instructed" or None (no checks)."""
    if settings.count == 0:
        return None
    if settings.kind == "trap" and traps < settings.count:
        raise SpineStudyError(
            f"[survey.attention] asks for {settings.count} trap checks but the manifest has {traps} trap clip(s); "
            'render them with `spinestudy stimuli`, or set kind = "instructed"'
        )
    if settings.kind == "instructed" or (settings.kind == "auto" and traps < settings.count):
        return "instructed"
    return "trap"


def positions(trials: int, settings: AttentionChecks) -> list[int]:
    """Places (0-based, in the whole sequence of trials and checks) of the checks: configured, or spread evenly."""
    total = trials + settings.count
    if settings.positions:
        chosen = sorted(settings.positions)
        if chosen[-1] >= total:
            raise SpineStudyError(
                f"[survey.attention] positions {list(settings.positions)}: the sequence has only {total} places "
                f"({trials} trials + {settings.count} checks)"
            )
        return chosen
    return [round(i * total / (settings.count + 1)) - 1 for i in range(1, settings.count + 1)]


def passed(expected: str, trap: bool, most: str, least: str, interact: str) -> bool:
    if trap:
        return least == expected
    return most + least + interact == expected


def instruction(expected: str, trap: bool) -> str:
    if trap:
        return (
            "Attention check: in this video one robot has fallen over or does not move. "
            "Please choose it as the least natural robot."
        )
    most, least, interact = (PANEL_NAMES[panel] for panel in expected)
    return (
        f"Attention check: whatever you think of this video, please answer {most} for the most natural, "
        f"{least} for the least natural and {interact} for the one you would most like to interact with."
    )
