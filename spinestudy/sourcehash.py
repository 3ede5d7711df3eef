"""The version of a package's code as a hash of its source files: the code part of a cache key.

A cached run or clip is reused only while its key is unchanged. A hand-bumped
version number is forgotten sooner or later, and then changed controller or
renderer code silently reuses stale results; a hash of the source cannot be
forgotten. It over-invalidates (a comment edit also misses the cache), which
costs time, never correctness.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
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
