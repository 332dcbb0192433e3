"""Writing files so that a reader never sees half of one, and hashing source files.

Every result file (BVH, recording, metrics.json, a cached motion or prior) is written under a
temporary name in its folder and renamed onto its own name when complete: a killed job
leaves either the old file or none, never a truncated one that looks finished.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """A temporary path beside `path` (ending in `suffix`: writers that pick the format by
    extension) to write to; renamed onto `path` when the block ends, removed if it raises."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}{suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write(path: str | os.PathLike, text: str) -> None:
    """Write `text` to `path` atomically (UTF-8, newlines as given)."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="") as f:
            f.write(text)


def code_hash(paths: Iterable[str | os.PathLike], salt: str = "") -> str:
    """12 hex digits of the SHA-1 of `salt` and the bytes of `paths` (in the order given): a
    cache keyed by it is invalidated by any edit of that source."""
    h = hashlib.sha1(salt.encode())
    for p in paths:
        h.update(Path(p).read_bytes())
    return h.hexdigest()[:12]
