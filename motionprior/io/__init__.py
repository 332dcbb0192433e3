"""Public contract (DESIGN.md): `motionprior.io.load_motion / save_bvh / MotionFormatError`.

The readers live in `motionprior.data.io`; this module re-exports them under the documented name.
"""

from motionprior.data.io import (
    UNITS,
    MotionFormatError,
    load_motion,
    read_amc,
    read_asf,
    read_bvh,
    save_bvh,
)

__all__ = [
    "load_motion",
    "save_bvh",
    "read_bvh",
    "read_amc",
    "read_asf",
    "MotionFormatError",
    "UNITS",
]
