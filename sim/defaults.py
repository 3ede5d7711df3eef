"""The sim stage's names and defaults that its commands show in `--help`.

Kept free of numpy, numba and DART so that `spinestudy simulate --help` answers
without loading the simulator; the modules that use them import them from here.
"""

from __future__ import annotations

# the spine strategies, each a section of sim/config/strategies.toml; time-real and time-opt share one class
STRATEGY_NAMES: tuple[str, ...] = ("fixed", "stiffness", "foot", "time-real", "time-opt")
# `--compat` is the option's older name, still accepted
ARM_OPTION = ("--compat", "arm")
ARM_HELP = "Comparison arm: none, or original (the original study's biases; spinestudy docs control)."
DEFAULT_ARM = "none"  # the comparison arm of a sweep: the plain simulator, not the original study's biases
SEARCH_DURATION_S = 10.0  # simulated seconds of each run of a parameter search
