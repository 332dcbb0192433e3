"""Shared fixtures: the real data root (../shared/data or $MOTIONPRIOR_DATA)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def data_root() -> Path:
    root = os.environ.get("MOTIONPRIOR_DATA") or str(REPO.parent / "shared" / "data")
    return Path(root)


@pytest.fixture(scope="session")
def data_dir() -> Path:
    root = data_root()
    if not (root / "catalog.csv").exists():
        pytest.fail(f"no data at {root}: set MOTIONPRIOR_DATA or put ../shared beside the repo")
    return root
