"""The version of a package's code as a hash of its source files: the code part of a cache key.

`imported_sources` narrows the files to those a module's import can execute, so
that editing a command or a plot does not count as a change of the runs.

A cached run or clip is reused only while its key is unchanged. A hand-bumped
version number is forgotten sooner or later, and then changed controller or
renderer code silently reuses stale results; a hash of the source cannot be
forgotten. It over-invalidates (a comment edit also misses the cache), which
costs time, never correctness.
"""

from __future__ import annotations

import ast
import hashlib
from collections.abc import Collection, Iterable
from pathlib import Path


def source_digest(root: Path, patterns: Iterable[str], extra: Iterable[Path] = ()) -> str:
    """sha256 over every file under `root` matching a glob of `patterns` (recursive), and the `extra`
    files, each as its path relative to `root` and its bytes, in sorted order.

    Paths are part of the hash, so renaming or moving a module counts as a change; caches
    (`__pycache__`) and anything else not matching the patterns do not.
    """
    root = Path(root)
    files = {path for pattern in patterns for path in root.rglob(pattern) if path.is_file()}
    files |= {Path(path) for path in extra}
    digest = hashlib.sha256()
    for path in sorted(files, key=lambda p: p.relative_to(root).as_posix()):
        if "__pycache__" in path.parts:
            continue
        name = path.relative_to(root).as_posix().encode("utf-8")
        content = path.read_bytes()
        digest.update(len(name).to_bytes(8, "little") + name + len(content).to_bytes(8, "little") + content)
    return digest.hexdigest()


def _module_file(base: Path, name: str) -> Path | None:
    """The source file of module `name` under `base` (a module or a package's __init__), None if it has none."""
    path = base.joinpath(*name.split("."))
    for candidate in (path.with_suffix(".py"), path / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _imported_names(path: Path, name: str) -> set[str]:
    """Every module `import` and `from ... import` statement of the file names, anywhere in it (a function's
    imports run too), with each `from X import y` also as `X.y` in case y is a submodule."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_bytes(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative to the module's package: `from . import x`, `from ..a import x`
                anchor = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                module = f"{anchor}.{node.module}" if node.module else anchor
            else:
                module = str(node.module)
            names.add(module)
            names.update(f"{module}.{alias.name}" for alias in node.names)
    return names


def imported_sources(base: Path, module: str, packages: Collection[str]) -> list[Path]:
    """The source files that importing `module` (found under `base`) can execute: it, every module of
    `packages` it imports directly or through another, inside functions too, and their packages' __init__.

    A static walk of the import statements, so it over-counts an import that a run never reaches (costing a
    cache miss, never a stale result) and never runs the code it reads.
    """
    seen: dict[str, Path] = {}
    pending = [module]
    while pending:
        name = pending.pop()
        parts = name.split(".")
        if name in seen or parts[0] not in packages:
            continue
        path = _module_file(base, name)
        if path is None:  # a name imported from a module, not a module itself
            continue
        seen[name] = path
        pending.extend(".".join(parts[:i]) for i in range(1, len(parts)))  # importing a.b runs a/__init__.py
        pending.extend(_imported_names(path, name))
    return sorted(seen.values())
