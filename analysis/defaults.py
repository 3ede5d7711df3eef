"""The analysis' defaults that `spinestudy analyse --help` shows, in a module free of SciPy and pandas."""

from __future__ import annotations

DEFAULT_RESAMPLES = 1000  # bootstrap resamples of the participants
REAL_DOG = "time-real"  # the hand-tuned strategy copied from real dogs (H3)
