"""Byte ranges of a clip file: what a proxy will send for a request, and how much of a file deliveries cover.

Plain rules over numbers and header strings (no Flask, no database), so the
watching rule's arithmetic is checked by hand in tests.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from werkzeug.http import parse_range_header

# Conditions under which nginx may answer 304 or 412 (no body) instead of the file.
BODILESS_CONDITIONS = ("if-modified-since", "if-none-match", "if-match", "if-unmodified-since")


def covered(ranges: Iterable[tuple[int, int]]) -> int:
    """Bytes in the union of half-open ranges [first, end): a range sent twice counts once."""
    total, reach = 0, 0
    for first, end in sorted(ranges):
        if end <= reach:
            continue
        total += end - max(first, reach)
        reach = end
    return total


def proxy_range(headers: Mapping[str, str], size: int) -> tuple[int, int] | None:
    """The range [first, end) a proxy told to send the file will send for these request headers, or None.

    None when it may send nothing of the file (a condition that can answer 304
    or 412, an unsatisfiable range) or something other than one byte range
    (several ranges, a unit other than `bytes`): such a request credits nothing.
    An `If-Range` that no longer matches makes the proxy send the whole file,
    which holds the range, so the range is what is certain.
    """
    lowered = {name.lower() for name in headers}
    if size <= 0 or any(condition in lowered for condition in BODILESS_CONDITIONS):
        return None
    header = next((value for name, value in headers.items() if name.lower() == "range"), None)
    if header is None:
        return (0, size)
    parsed = parse_range_header(header)
    return None if parsed is None else parsed.range_for_length(size)
