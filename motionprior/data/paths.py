"""Where the project's config tree and data live."""

from __future__ import annotations

import os
from pathlib import Path


def config_dir() -> Path:
    """The Hydra config tree: $MOTIONPRIOR_CONF, else `conf/` beside the package (repo layout)."""
    env = os.environ.get("MOTIONPRIOR_CONF")
    path = Path(env) if env else Path(__file__).resolve().parents[2] / "conf"
    if not path.is_dir():
        raise FileNotFoundError(f"config directory {path} not found (set MOTIONPRIOR_CONF)")
    return path


def default_data_root() -> Path:
    """$MOTIONPRIOR_DATA, else ../shared/data beside the repository."""
    env = os.environ.get("MOTIONPRIOR_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[3] / "shared" / "data"
