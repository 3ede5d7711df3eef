"""Amazon Mechanical Turk's ExternalQuestion: which submit hosts are MTurk's, where a HIT is posted, who may frame it.

MTurk opens the study in an iframe on its worker site with `workerId`,
`assignmentId`, `hitId` and `turkSubmitTo` (production or the sandbox) on the
link; the HIT is submitted by a form posting `assignmentId` to
`<turkSubmitTo>/mturk/externalSubmit`. Only the hosts MTurk uses are accepted,
so a crafted link cannot make the completion page post anywhere else.
"""

from __future__ import annotations

from urllib.parse import urlsplit

from survey_app.inputs import Rejected

PREVIEW_ASSIGNMENT = "ASSIGNMENT_ID_NOT_AVAILABLE"  # the assignmentId of a HIT being previewed, not yet accepted
SUBMIT_PATH = "/mturk/externalSubmit"
# MTurk's worker sites (production, sandbox, the classic one), which show the HIT in an iframe
FRAME_ANCESTORS = ("https://worker.mturk.com", "https://workersandbox.mturk.com", "https://www.mturk.com")


def submit_origin(turk_submit_to: str, allowed: tuple[str, ...]) -> str:
    """The origin a HIT is submitted to, from the link's `turkSubmitTo`; anything but an allowed host is refused."""
    parts = urlsplit(turk_submit_to.strip())
    origin = f"{parts.scheme}://{parts.netloc}".lower()
    if origin not in allowed or parts.path not in ("", "/") or parts.query or parts.fragment:
        raise Rejected("invalid", f"the link's turkSubmitTo must be one of MTurk's ({', '.join(allowed)})")
    return origin


def submit_url(origin: str) -> str:
    return origin + SUBMIT_PATH
