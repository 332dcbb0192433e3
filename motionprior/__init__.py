"""motionprior: statistical human-motion priors and MAP full-body reconstruction from markers.

    import motionprior
    prior = motionprior.fit_prior("fa", data="walking", db="self", limit=4)  # -> Prior
    motion = motionprior.reconstruct("take.c3d", prior=prior)                # -> Motion
    motion.local_rotations, motion.root_positions    # (T, 22, 3, 3), (T, 3) metres
    motionprior.Prior.load("prior.pt")               # a saved prior, self-describing

The names below are imported on first use, so `import motionprior` stays cheap (no torch).
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

# public name -> the module that defines it
_LAZY = {
    "reconstruct": "motionprior.api",
    "fit_prior": "motionprior.api",
    "compose_config": "motionprior.api",
    "Prior": "motionprior.priors.bundle",
    "load_prior": "motionprior.priors.io",
    "Motion": "motionprior.data.motion",
    "Recording": "motionprior.data.io.recording",
    "load_motion": "motionprior.data.io",
    "save_bvh": "motionprior.data.io",
    "ConfigError": "motionprior.errors",
    "InputError": "motionprior.errors",
}
__all__ = ["__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'motionprior' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
