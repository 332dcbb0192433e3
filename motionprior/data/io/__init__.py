"""Reading and writing motion files: BVH and CMU ASF/AMC, in metres."""

from __future__ import annotations

import os

from motionprior.data.io.asf_amc import read_amc, read_asf
from motionprior.data.io.bvh import read_bvh, save_bvh
from motionprior.data.io.errors import MotionFormatError
from motionprior.data.io.units import UNITS
from motionprior.data.motion import Motion

__all__ = [
    "load_motion",
    "save_bvh",
    "read_bvh",
    "read_amc",
    "read_asf",
    "MotionFormatError",
    "UNITS",
]


def load_motion(
    path: str | os.PathLike, *, asf: str | os.PathLike | None = None, units: str | float = "auto"
) -> Motion:
    """Load a .bvh, or an .amc (with its .asf found beside it, or given as `asf`).

    units: "auto" (guessed for BVH; the ASF's own unit for AMC), a name in UNITS, or metres per
    file unit. Raises MotionFormatError, naming the file and line, on malformed input.
    """
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext == ".bvh":
        return read_bvh(path, units=units)
    if ext == ".amc":
        return read_amc(path, asf=asf, units="asf" if units == "auto" else units)
    raise MotionFormatError(path, f"unknown motion file type {ext!r} (expected .bvh or .amc)")
