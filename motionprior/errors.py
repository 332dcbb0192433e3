"""The errors a bad option or input ends in: one line naming the option or file, no traceback.

The command-line entry points (motionprior.cli) print them as `<prog>: error: ...` and exit
non-zero; `fit(cfg)`, `evaluate(cfg)` and `reconstruct(cfg)` raise them.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any


class ConfigError(Exception):
    """A bad option value or a missing file: reported in one line, no traceback."""


class InputError(ConfigError):
    """A bad input of a reconstruction (file, recording, option)."""


def existing_file(
    name: str, value: Any, *, option: bool = True, error: type[ConfigError] = ConfigError
) -> Path:
    """The file `value` (~ expanded) or `error`: "name=value: no such file" for an option,
    "name /expanded/path: no such file" (option=False) for a file named in prose."""
    path = Path(os.path.expanduser(str(value)))
    label = f"{name}={value}" if option else f"{name} {path}"
    if not path.exists():
        raise error(f"{label}: no such file")
    if not path.is_file():
        raise error(f"{label}: not a file")
    return path
