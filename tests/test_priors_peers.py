"""scikit-learn as oracle: same model, same start -> same likelihood; responsibilities agree."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from prior_windows import BVH_CLIPS, real_windows
from sklearn.decomposition import PCA, FactorAnalysis
from sklearn.mixture import GaussianMixture

from motionprior.priors import FullPrior, build_prior

SKLEARN_TYPE = {"full": "full", "diag": "diag", "isotropic": "spherical"}


@pytest.fixture(scope="module")
def windows(data_dir):
    return real_windows(data_dir)


@pytest.fixture(scope="module")
def bvh_windows(data_dir):
    return real_windows(data_dir, BVH_CLIPS)


def sklearn_precisions(prior, kind: str) -> np.ndarray:
    cov = prior.covariance_matrices().numpy()
    if kind == "full":
        prec = np.linalg.inv(cov)
        return 0.5 * (prec + prec.transpose(0, 2, 1))
    if kind == "diag":
        return 1.0 / np.diagonal(cov, axis1=1, axis2=2)
    return 1.0 / cov[:, 0, 0]


@pytest.mark.parametrize("name", ["full", "diag", "isotropic"])
def test_mixtures_reach_the_sklearn_likelihood_from_the_same_start(name, windows):
    kind = SKLEARN_TYPE[name]
    # reg_covar 1e-8: sklearn adds it to the variances, we floor them at it; on these windows
    # (pairs of nearly equal poses, eigenvalues down to ~1e-7) 1e-6 would make that difference
    # visible and this test is about the EM, not the regulariser
    kw = {"n_components": 4, "reg_covar": 1e-8}
    start = build_prior(name, max_iter=0, **kw).fit(windows)  # k-means++ start, no EM step
    ours = build_prior(name, max_iter=500, tol=1e-9, **kw).fit(windows)
    sk = GaussianMixture(
        4,
        covariance_type=kind,
        weights_init=start.weights.numpy(),
        means_init=start.means.numpy(),
        precisions_init=sklearn_precisions(start, kind),
        reg_covar=1e-8,
        tol=1e-9,
        max_iter=500,
        init_params="random_from_data",  # overridden by the three *_init above
    ).fit(windows.numpy())
    a, b = ours.score(windows), sk.score(windows.numpy())
    print(
        f"\n{name:<10} ours {a:.6f}  sklearn GaussianMixture({kind!r}) {b:.6f}  "
        f"rel {(a - b) / abs(b):+.2e}"
    )
    assert abs(a - b) <= 5e-3 * abs(b)


def test_fa_single_component_matches_sklearn_factor_analysis(bvh_windows):
    # BVH windows: every joint has 3 DOF. On the ASF windows 1-DOF joints give exactly collinear
    # columns (Heywood cases) where both FA fits stall in different corners of a flat optimum.
    X = bvh_windows
    ours = build_prior("fa", n_components=1, latent_dim=5, reg_covar=1e-12, tol=1e-7, max_iter=3000)
    ours.fit(X)
    sk = FactorAnalysis(n_components=5, tol=1e-6, max_iter=3000, random_state=0).fit(X.numpy())
    a, b = ours.score(X), sk.score(X.numpy())
    print(f"\nfa K=1 ours {a:.6f}  sklearn FactorAnalysis {b:.6f}  rel {(a - b) / abs(b):+.2e}")
    assert abs(a - b) <= 1e-3 * abs(b)


@pytest.mark.parametrize("source", ["asf", "bvh"])
def test_ppca_single_component_matches_sklearn_pca(source, windows, bvh_windows):
    X = windows if source == "asf" else bvh_windows
    ours = build_prior(
        "ppca", n_components=1, latent_dim=5, reg_covar=1e-12, tol=1e-8, max_iter=2000
    )
    ours.fit(X)
    sk = PCA(n_components=5).fit(X.numpy())
    a, b = ours.score(X), sk.score(X.numpy())
    print(f"\nppca K=1 {source} ours {a:.6f}  sklearn PCA {b:.6f}  rel {(a - b) / abs(b):+.2e}")
    assert abs(a - b) <= 1e-3 * abs(b)
    # the ML noise is the mean of the discarded eigenvalues
    assert float(ours.noise[0]) == pytest.approx(sk.noise_variance_, rel=1e-3)


def test_responsibilities_match_sklearn_with_uneven_weights():
    gen = np.random.default_rng(0)
    d = 3
    w = np.array([0.90, 0.09, 0.01])
    mu = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 1.0], [0.0, 2.5, -1.0]])
    a = gen.normal(size=(3, d, d))
    cov = a @ a.transpose(0, 2, 1) + 0.3 * np.eye(d)
    lab = gen.choice(3, size=5000, p=w)
    X = np.stack([gen.multivariate_normal(mu[k], cov[k]) for k in lab])
    ours = FullPrior.from_params(*(torch.from_numpy(v) for v in (w, mu, cov)))
    sk = GaussianMixture(3, covariance_type="full")
    sk.weights_, sk.means_, sk.covariances_ = w, mu, cov
    sk.precisions_cholesky_ = np.linalg.cholesky(np.linalg.inv(cov))
    ref = sk.predict_proba(X)
    got = ours.responsibilities(torch.from_numpy(X)).numpy()
    assert np.abs(got - ref).max() < 1e-10
    # the rare component really is responsible somewhere
    assert (got[:, 2] > 0.5).sum() > 10
    np.testing.assert_allclose(
        ours.log_prob(torch.from_numpy(X)).numpy(), sk.score_samples(X), rtol=1e-10
    )
