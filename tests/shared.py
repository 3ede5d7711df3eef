"""Artefacts several test modules share, built once per session even when pytest-xdist runs several workers."""

from __future__ import annotations

import os
import pickle
import shutil
import subprocess
import sys
import sysconfig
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


REPO = Path(__file__).resolve().parents[1]
CHECKOUT_ONLY = (".*", "build", "*.egg-info", "__pycache__", "test-artifacts", "stimuli", "demo", "survey.db*")


def spinestudy_wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The project's wheel, built once per session from a clean copy of the checkout (setuptools would add a
    stale build/lib of the checkout to it)."""

    def build(folder: Path) -> Path:
        source = folder / "source"
        shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(*CHECKOUT_ONLY))
        subprocess.run(
            [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(folder)]
            + [str(source)],
            check=True,
            capture_output=True,
            timeout=300,
        )
        shutil.rmtree(source)
        (wheel,) = folder.glob("spinestudy-*.whl")
        return wheel

    return build_once(tmp_path_factory, "wheel", build)


def install_wheel(wheel: Path, venv: Path, python: str = sys.executable) -> Path:
    """A fresh virtualenv of `python` at `venv` with the wheel installed and its dependencies reached through
    a .pth line to this interpreter's site-packages: a .pth line adds a folder but does not run that folder's
    .pth files, so the checkout's editable install stays out. Returns the folder the .pth line names.

    The dependencies' own console scripts (gunicorn's) are written into the virtualenv as pip writes them,
    since pip installed those packages elsewhere."""
    subprocess.run([python, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    inside = venv / "bin" / "python"
    purelib = subprocess.run(
        [inside, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    heavy = sysconfig.get_paths()["purelib"]
    Path(purelib, "heavy-dependencies.pth").write_text(heavy + "\n", encoding="utf-8")
    subprocess.run(
        [inside, "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    launcher = venv / "bin" / "gunicorn"
    launcher.write_text(
        f"#!{inside}\nimport sys\nfrom gunicorn.app.wsgiapp import run\nsys.exit(run())\n", encoding="utf-8"
    )
    launcher.chmod(0o755)
    return Path(purelib)
