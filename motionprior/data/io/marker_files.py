"""Any marker recording on disk -> `Recording`, by extension.

.csv / .npz: motionprior's own recordings (`motionprior.data.io.recording`); .c3d: `io.c3d`; .trc:
`io.trc`. `units` and `up` are what a C3D/TRC file is read with where it does not say itself
(None: each format's default: C3D mm and Z up, TRC mm and Y up); .csv/.npz carry their units
and are Y up.
"""

from __future__ import annotations

import os
from pathlib import Path

from motionprior.data.io.c3d import read_c3d
from motionprior.data.io.recording import Recording, read_recording
from motionprior.data.io.trc import read_trc

EXTENSIONS = (".csv", ".npz", ".c3d", ".trc")


def read_marker_file(
    path: str | os.PathLike, *, units: str | None = None, up: str | None = None
) -> Recording:
    """Read a marker recording of any supported type. Raises FileNotFoundError, or
    ValueError (MotionFormatError for C3D/TRC) with one line naming the file."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext in (".csv", ".npz"):
        return read_recording(path)
    opts = {k: v for k, v in (("units", units), ("up", up)) if v is not None}
    if ext == ".c3d":
        return read_c3d(path, **opts)
    if ext == ".trc":
        return read_trc(path, **opts)
    raise ValueError(f"{path}: unknown marker file type {ext!r} (expected one of {EXTENSIONS})")
