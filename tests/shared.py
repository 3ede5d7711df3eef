"""Artefacts several test modules share, built once per session even when pytest-xdist runs several workers."""

from __future__ import annotations

import os
import pickle
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import pytest
from filelock import FileLock

T = TypeVar("T")


def session_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The session's folder that every worker sees: under xdist, the parent of the workers' own base folders."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def build_once(tmp_path_factory: pytest.TempPathFactory, name: str, build: Callable[[Path], T]) -> T:
    """`build(folder)`'s result for the folder `name`: the first worker to ask builds it under a file lock,
    the others wait and read the same result back (pickled beside it)."""
    folder = session_root(tmp_path_factory) / name
    result = folder.with_name(f"{name}.pickle")
    with FileLock(folder.with_name(f"{name}.lock")):
        if not result.is_file():
            result.write_bytes(pickle.dumps(build(folder)))
        value: T = pickle.loads(result.read_bytes())
    return value
