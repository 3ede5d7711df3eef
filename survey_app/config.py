"""Where the survey finds its data: deployment settings, read from the CLI or the environment.

The study design itself (consent text, policies, exclusion rules) is in the
study TOML; this is only what differs between a laptop and a server.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from spinestudy.study import DEFAULT_STUDY_FILE

DEFAULT_DATABASE_URL = "sqlite:///data/survey.db"
DEFAULT_STIMULI_DIR = Path("data/stimuli")
MAX_REQUEST_BYTES = 64 * 1024  # an answer is < 2 KiB; anything near this is not a participant


@dataclass(frozen=True)
class SurveyConfig:
    database_url: str = DEFAULT_DATABASE_URL
    stimuli_dir: Path = DEFAULT_STIMULI_DIR
    study_file: Path = DEFAULT_STUDY_FILE
    secure_cookies: bool = False  # set behind HTTPS
    max_request_bytes: int = MAX_REQUEST_BYTES

    @classmethod
    def from_env(cls) -> SurveyConfig:
        """The settings gunicorn workers get: DATABASE_URL, SPINESTUDY_STIMULI, SPINESTUDY_STUDY, SPINESTUDY_SECURE_COOKIES."""
        return cls(
            database_url=os.environ.get("DATABASE_URL", DEFAULT_DATABASE_URL),
            stimuli_dir=Path(os.environ.get("SPINESTUDY_STIMULI", DEFAULT_STIMULI_DIR)),
            study_file=Path(os.environ.get("SPINESTUDY_STUDY", DEFAULT_STUDY_FILE)),
            secure_cookies=os.environ.get("SPINESTUDY_SECURE_COOKIES", "") in ("1", "true", "yes"),
        )
