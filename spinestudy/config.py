"""The one typed configuration layer: TOML tables in, frozen pydantic models out.

Every configuration file (study, gaits, strategies, controller, search, ...) is
read through `parse_config` / `load_config` into a model derived from
`ConfigModel`. The model forbids unknown keys (a misspelt key would otherwise
fall back to a default), enforces types (`"800"` is not a number, `true` is not
1) and refuses NaN and infinity. A rejection is one `SpineStudyError` line
naming the file and the dotted key, never a pydantic traceback.

Field types: use `Float`, `Int`, `Bool` and `Str` below (and `Positive`, `NonNegative`
for numbers with a sign) rather than the bare builtins. They are strict, so TOML's own types must match, except that an
integer is a valid float (`kp = 32`). Lists in TOML become tuples.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, TypeVar

from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError

from spinestudy.errors import SpineStudyError
from spinestudy.tomlfile import read_toml

Float = Annotated[float, Strict()]
Int = Annotated[int, Strict()]
Bool = Annotated[bool, Strict()]
Str = Annotated[str, Strict()]
Positive = Annotated[float, Strict(), Field(gt=0.0)]  # a gain, a duration, a length
NonNegative = Annotated[float, Strict(), Field(ge=0.0)]  # a weight, a damping

M = TypeVar("M", bound="ConfigModel")


class ConfigModel(BaseModel):
    """Base of every configuration model: frozen, no unknown keys, finite numbers only."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, validate_default=True)


def parse_config(raw: dict[str, Any], model: type[M], source: str) -> M:
    """Validate a parsed TOML table against `model`; errors name `source` and the key."""
    try:
        return model.model_validate(raw)
    except ValidationError as err:
        raise SpineStudyError(f"{source}: {describe(err)}") from None


def load_config(path: Path, model: type[M], what: str) -> M:
    """Read the TOML file at `path` (named `what` in errors) and validate it against `model`."""
    return parse_config(read_toml(path, what), model, str(path))


def describe(err: ValidationError) -> str:
    """The first problem of a validation error as one line: `key.sub: message (got value)`.

    An unknown key comes first: it is usually a misspelling of the key also reported missing.
    """
    problems = err.errors(include_url=False)
    first = next((p for p in problems if p["type"] == "extra_forbidden"), problems[0])
    key = ".".join(str(part) for part in first["loc"]) or "(top level)"
    if first["type"] == "extra_forbidden":
        return f"unknown key {key!r}"
    if first["type"] == "missing" and isinstance(first["loc"][-1], int):  # a fixed-length tuple
        owner = ".".join(str(part) for part in first["loc"][:-1])
        return f"{owner}: needs at least {first['loc'][-1] + 1} values, got {first.get('input')!r}"
    if first["type"] == "missing":
        return f"missing key {key!r}"
    if first["type"] == "value_error":  # a model's own consistency check
        message = first["msg"].removeprefix("Value error, ")
        return message if not first["loc"] else f"{key}: {message}"
    more = f" (and {err.error_count() - 1} more problem(s))" if err.error_count() > 1 else ""
    return f"{key}: {first['msg'].rstrip('.')}, got {first.get('input')!r}{more}"
