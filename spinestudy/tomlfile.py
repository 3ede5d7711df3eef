"""Reading the TOML files that hold spinestudy's configuration."""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from spinestudy.errors import SpineStudyError


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """Parse a TOML file; a missing, unreadable or malformed file is a SpineStudyError naming `what`."""
    try:
        return tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as err:
        raise SpineStudyError(f"cannot read {what} {path}: {err.strerror}") from err
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise SpineStudyError(f"{what} {path} is not valid TOML: {err}") from err


def read_validated(path: Path, what: str, parse: Callable[[dict[str, Any], str], object]) -> dict[str, Any]:
    """The raw table of a parameter file once `parse(raw, source)` has accepted it.

    Runs record and hash the raw table, not the parsed dataclass, so a bad file
    must still fail here, when it is read.
    """
    raw = read_toml(path, what)
    parse(raw, str(path))
    return raw
