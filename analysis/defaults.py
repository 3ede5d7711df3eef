"""The analysis' defaults that `spinestudy analyse --help` shows, in a module free of SciPy and pandas."""

from __future__ import annotations

from spinestudy.study import REAL_DOG as REAL_DOG  # the hand-tuned strategy copied from real dogs (H3)

DEFAULT_RESAMPLES = 1000  # bootstrap resamples of the participants
