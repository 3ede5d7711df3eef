"""Physical and design constants shared by more than one stage, each defined once."""

from __future__ import annotations

GRAVITY_MPS2 = 9.81  # the original simulation's and CoT's g
PANELS = ("L", "M", "R")  # the three robots of a triad, left to right on screen
