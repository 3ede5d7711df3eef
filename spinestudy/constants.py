"""Physical and design constants shared by more than one stage, each defined once."""

from __future__ import annotations

GRAVITY_MPS2 = 9.81  # the original simulation's and CoT's g
PANELS = ("L", "M", "R")  # the three robots of a triad, left to right on screen

# Where the survey's data are, read alike by the server (gunicorn's environment) and by every command whose
# --db, --study or --stimuli is not given: one configuration for both (docs/deploy.md, *Environment*).
DATABASE_URL_ENV = "DATABASE_URL"  # --db
STUDY_ENV = "SPINESTUDY_STUDY"  # --study
STIMULI_ENV = "SPINESTUDY_STIMULI"  # --stimuli
DEFAULT_DATABASE_URL = "sqlite:///data/survey.db"
DEFAULT_STIMULI_DIR = "data/stimuli"
