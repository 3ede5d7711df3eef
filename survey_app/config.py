"""Where the survey finds its data: deployment settings, read from the CLI or the environment.

The study design itself (consent text, policies, exclusion rules) is in the
study TOML; this is only what differs between a laptop and a server.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from spinestudy.constants import DATABASE_URL_ENV, DEFAULT_DATABASE_URL, STIMULI_ENV, STUDY_ENV
from spinestudy.constants import DEFAULT_STIMULI_DIR as DEFAULT_STIMULI
from spinestudy.errors import SpineStudyError
from spinestudy.study import DEFAULT_STUDY_FILE

__all__ = ["DEFAULT_DATABASE_URL", "DEFAULT_STIMULI_DIR", "MEDIA_SENDERS", "MTURK_SUBMIT_HOSTS", "SurveyConfig"]

DEFAULT_STIMULI_DIR = Path(DEFAULT_STIMULI)
MEDIA_SENDERS = ("app", "x-accel-redirect", "x-sendfile")
MAX_REQUEST_BYTES = 64 * 1024  # an answer is < 2 KiB; anything near this is not a participant
# The `turkSubmitTo` values MTurk sends: production and the requester sandbox. Nothing else is posted to.
MTURK_SUBMIT_HOSTS = ("https://www.mturk.com", "https://workersandbox.mturk.com")


@dataclass(frozen=True)
class SurveyConfig:
    database_url: str = DEFAULT_DATABASE_URL
    stimuli_dir: Path = DEFAULT_STIMULI_DIR
    study_file: Path = DEFAULT_STUDY_FILE
    secure_cookies: bool = False  # set behind HTTPS
    max_request_bytes: int = MAX_REQUEST_BYTES
    proxies: int = 0  # reverse proxies in front that append X-Forwarded-For (nginx: 1); 0 trusts no header
    # the study's [survey] settings this deployment replaces, e.g. the demo's (spinestudy.run.DEMO_SURVEY)
    survey_overrides: Mapping[str, object] = field(default_factory=dict)
    media_sender: str = "app"  # who sends clip bytes once the app authorised them: app, x-accel-redirect, x-sendfile
    media_prefix: str = "/protected-stimuli/"  # X-Accel-Redirect: nginx's internal location for the stimuli folder
    clock_skew_s: float = 0.0  # this host's clock is off by this much (a test of hosts whose clocks disagree)
    # where an MTurk HIT may be submitted; set in code only (a test's stand-in for MTurk), never from the environment
    mturk_submit_hosts: tuple[str, ...] = MTURK_SUBMIT_HOSTS

    @classmethod
    def from_env(cls) -> SurveyConfig:
        """The settings gunicorn workers get: DATABASE_URL, SPINESTUDY_STIMULI, SPINESTUDY_STUDY,
        SPINESTUDY_SECURE_COOKIES, SPINESTUDY_PROXIES, SPINESTUDY_MEDIA_SENDER, SPINESTUDY_MEDIA_PREFIX,
        SPINESTUDY_CLOCK_SKEW_S."""
        proxies = os.environ.get("SPINESTUDY_PROXIES", "0")
        if not proxies.isdigit() or int(proxies) > 10:
            raise SpineStudyError(f"SPINESTUDY_PROXIES must be the number of reverse proxies (0-10), not {proxies!r}")
        sender = os.environ.get("SPINESTUDY_MEDIA_SENDER", "app")
        if sender not in MEDIA_SENDERS:
            raise SpineStudyError(f"SPINESTUDY_MEDIA_SENDER must be one of {', '.join(MEDIA_SENDERS)}, not {sender!r}")
        prefix = os.environ.get("SPINESTUDY_MEDIA_PREFIX", "/protected-stimuli/")
        if not (prefix.startswith("/") and prefix.endswith("/")):
            raise SpineStudyError(f"SPINESTUDY_MEDIA_PREFIX must start and end with '/', not {prefix!r}")
        skew = os.environ.get("SPINESTUDY_CLOCK_SKEW_S", "0")
        try:
            clock_skew_s = float(skew)
        except ValueError:
            clock_skew_s = math.nan
        if not math.isfinite(clock_skew_s) or abs(clock_skew_s) > 86_400:
            raise SpineStudyError(f"SPINESTUDY_CLOCK_SKEW_S must be seconds (within a day), not {skew!r}")
        return cls(
            database_url=os.environ.get(DATABASE_URL_ENV, DEFAULT_DATABASE_URL),
            stimuli_dir=Path(os.environ.get(STIMULI_ENV, DEFAULT_STIMULI_DIR)),
            study_file=Path(os.environ.get(STUDY_ENV, DEFAULT_STUDY_FILE)),
            secure_cookies=os.environ.get("SPINESTUDY_SECURE_COOKIES", "") in ("1", "true", "yes"),
            proxies=int(proxies),
            media_sender=sender,
            media_prefix=prefix,
            clock_skew_s=clock_skew_s,
        )
