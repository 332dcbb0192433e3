"""The one exception every reader raises for malformed input."""

from __future__ import annotations

import os


class MotionFormatError(ValueError):
    """A motion file could not be parsed. The message names the file and the line (or frame)."""

    def __init__(self, path: str | os.PathLike, message: str, line: int | None = None):
        self.path = os.fspath(path)
        self.line = line
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


def read_text(path: str | os.PathLike) -> list[str]:
    """The file's lines (CRLF, CR or LF), or MotionFormatError if it is empty or not text."""
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as e:
        raise MotionFormatError(path, f"cannot read file ({e.strerror})") from None
    if not raw.strip():
        raise MotionFormatError(path, "file is empty")
    if b"\x00" in raw[:65536]:
        raise MotionFormatError(path, "binary data (NUL bytes), not a text motion file", line=1)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    bad = sum(1 for ch in text[:4096] if ord(ch) < 32 and ch not in "\t\r\n\f\v")
    if bad > 8:
        raise MotionFormatError(path, "binary data (control characters), not a text motion file", 1)
    return text.splitlines()
