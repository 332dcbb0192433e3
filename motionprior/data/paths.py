"""Where the config tree, the data and the results live, whatever the current directory.

- configs: the package's own `motionprior/conf/` (package data), or $MOTIONPRIOR_CONF;
- data root (the folder holding catalog.csv): `data.root=`, else $MOTIONPRIOR_DATA, else
  `<user data dir>/data` (Linux: ~/.local/share/motionprior/data), where
  `motionprior-data download` puts what it fetches;
- results (`paths.runs`: fitted priors, reconstructions, evaluation jobs, the cache):
  `paths.runs=`, else $MOTIONPRIOR_RUNS, else `<user data dir>/runs`. One place per user, so
  a command run from any directory finds the priors it already fitted; `paths.runs=runs`
  writes under the current directory instead.

The config tree names these through the resolvers `${mp_data_root:}` and `${mp_runs:}`,
registered on import.
"""

from __future__ import annotations

import os
from importlib.resources import files
from pathlib import Path

from omegaconf import OmegaConf


def config_dir() -> Path:
    """The Hydra config tree: $MOTIONPRIOR_CONF, else the package's `conf/` (package data)."""
    env = os.environ.get("MOTIONPRIOR_CONF")
    path = Path(env) if env else Path(str(files("motionprior").joinpath("conf")))
    if not path.is_dir():
        raise FileNotFoundError(f"config directory {path} not found (set MOTIONPRIOR_CONF)")
    return path


def user_dir() -> Path:
    """The per-user folder of motionprior (platformdirs: ~/.local/share/motionprior on Linux,
    ~/Library/Application Support/motionprior on macOS, %LOCALAPPDATA%\\motionprior on
    Windows)."""
    from platformdirs import user_data_path

    return user_data_path("motionprior", appauthor=False)


def default_data_root() -> Path:
    """$MOTIONPRIOR_DATA, else <user data dir>/data."""
    env = os.environ.get("MOTIONPRIOR_DATA")
    return Path(env).expanduser() if env else user_dir() / "data"


def default_runs_dir() -> Path:
    """$MOTIONPRIOR_RUNS, else <user data dir>/runs."""
    env = os.environ.get("MOTIONPRIOR_RUNS")
    return Path(env).expanduser() if env else user_dir() / "runs"


OmegaConf.register_new_resolver("mp_data_root", lambda: str(default_data_root()), replace=True)
OmegaConf.register_new_resolver("mp_runs", lambda: str(default_runs_dir()), replace=True)
