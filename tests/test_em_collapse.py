"""EM's collapse test at the tables' settings: healthy components are never re-seeded, truly
collapsed ones (duplicated rows) still are.

The tables' priors: K=50, reg_covar 3e-2, every 4th window of the walking clips, the
evaluation's 21-joint layout (PoseFeaturizer.full). Here every 4th walking clip of the catalog
(a quarter of the windows; the property is per component, and a fit on all 21,616 windows
behaves the same, see docs/results.md).
"""

from __future__ import annotations

import warnings

import pytest
import torch

from motionprior.data import canonical
from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.evaluation.prior_cache import training_windows
from motionprior.features import PoseFeaturizer
from motionprior.priors import ConvergenceWarning, PriorWarning, build_prior

TABLES = {"n_components": 50, "latent_dim": 5, "reg_covar": 3e-2, "tol": 1e-4, "max_iter": 100}


@pytest.fixture(scope="module")
def walking_windows(data_dir, tmp_path_factory) -> torch.Tensor:
    cat = Catalog.read(data_dir)
    clips = cat.select(category="walking").clips[::4]
    motions = load_canonical(cat, clips, 120, tmp_path_factory.mktemp("motions"), progress=False)
    feat = PoseFeaturizer.full(len(canonical.JOINTS))
    return training_windows(motions, feat, window=1, stride=4)


def fit_messages(name: str, X: torch.Tensor, **kw) -> tuple[object, list[str]]:
    prior = build_prior(name, **{**TABLES, **kw})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        prior.fit(X)
    msgs = [
        str(w.message)
        for w in caught
        if issubclass(w.category, PriorWarning) and not issubclass(w.category, ConvergenceWarning)
    ]
    return prior, msgs


@pytest.mark.slow
@pytest.mark.parametrize("name", ["isotropic", "diag", "fa"])
def test_healthy_components_are_not_reseeded_at_the_tables_settings(name, walking_windows):
    X = walking_windows
    assert X.shape[1] == 132 and X.shape[0] > 3000
    prior, msgs = fit_messages(name, X)
    assert not [m for m in msgs if "re-seeded" in m or "collapsed" in m], msgs
    if name == "isotropic":
        # the settings are ones where the old rule ("every variance <= 2 reg_covar") misfires:
        # most of these healthy components have a natural variance under 2 x 3e-2
        assert int((prior.variances <= 2 * TABLES["reg_covar"]).sum()) >= 25


@pytest.mark.slow
@pytest.mark.parametrize("precision", ["mixed", "float64"])
@pytest.mark.parametrize("name", ["isotropic", "diag", "fa", "ppca", "full"])
def test_a_component_on_duplicated_rows_is_collapsed_and_reseeded(name, precision, walking_windows):
    """40 copies of one window, far from the others: k-means++ gives them a component of their
    own, whose points are identical (spread 0 before the floor): re-seeded, as before."""
    X = walking_windows[:1500]
    dup = (X[:1] + 3.0).repeat(40, 1)
    X = torch.cat([X, dup])
    kw = {"n_components": 8, "precision": precision, "max_iter": 30}
    prior, msgs = fit_messages(name, X, **kw)
    assert any("empty or collapsed; re-seeded" in m for m in msgs), msgs
    for buf in prior.buffers():
        assert torch.isfinite(buf).all()
