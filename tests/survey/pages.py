"""What a participant reads off a trial page's HTML, for the tests that drive the pages themselves."""

from __future__ import annotations

import re

from survey_app.simulate import attention_answer

CHECK = re.compile(r'data-check="(trap|instructed)"')
INSTRUCTED = re.compile(
    r"answer (Left|Middle|Right) for the most natural, (Left|Middle|Right) for the least natural "
    r"and (Left|Middle|Right) for"
)


def checked_answer(page: str, trap_panel: str | None) -> tuple[str, str, str, str] | None:
    """The answer an attentive participant gives to the attention check on this page, as its instruction
    reads; None for a normal trial."""
    check = CHECK.search(page)
    named = INSTRUCTED.search(page)
    instructed = (
        None
        if named is None
        else dict(zip(("most_natural", "least_natural", "interact"), (n[0] for n in named.groups()), strict=True))
    )
    return attention_answer(check.group(1) if check else None, instructed, trap_panel)
