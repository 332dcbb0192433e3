"""Shared fixtures: the real data root (../shared/data or $MOTIONPRIOR_DATA) and a small walk
prior with a held-out clip."""

from __future__ import annotations

import os
import warnings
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


@pytest.fixture(scope="session")
def walks(data_dir, tmp_path_factory):
    """Four CMU ASF walks at 60 Hz: three train a small fa prior (K=8, d=4), the fourth is held
    out. Returns (PoseFeaturizer, prior, held-out Motion of 90 frames)."""
    from motionprior.data.cache import load_canonical
    from motionprior.data.catalog import Catalog
    from motionprior.evaluation.prior_cache import training_windows
    from motionprior.features import PoseFeaturizer
    from motionprior.priors import ConvergenceWarning, build_prior

    cat = Catalog.read(data_dir)
    clips = cat.select(category="walking", skeleton="cmu-asf").clips[:4]
    motions = load_canonical(cat, clips, 60, tmp_path_factory.mktemp("motions"), progress=False)
    train, test = motions[1:], motions[0].slice(0, 90)
    feat = PoseFeaturizer.fit(train)
    X = training_windows(train, feat, window=1, stride=2)
    with warnings.catch_warnings():  # 30 EM steps are enough for these tests
        warnings.simplefilter("ignore", ConvergenceWarning)
        prior = build_prior("fa", n_components=8, latent_dim=4, max_iter=30, seed=0).fit(X)
    return feat, prior, test
