"""scikit-learn as oracle: same model, same start -> the same likelihood to 1e-6 relative;
responsibilities agree."""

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


@pytest.fixture(scope="module")
def pc_windows(windows):
    """The ASF windows projected on their 10 leading principal components. The raw windows
    have exactly singular per-component covariances (a 1-DOF joint's rotation vector keeps a
    fixed axis, and joints that a clip never moves), so a full-covariance ML fit does not exist
    there and each library's regulariser (we floor eigenvalues, sklearn adds reg_covar) would
    decide the answer; on these 10 coordinates every component's covariance is well inside the
    positive definite cone and the two EMs fit the same, unregularised model."""
    Xc = windows - windows.mean(0)
    return (Xc @ torch.linalg.svd(Xc, full_matrices=False).Vh[:10].T).contiguous()


def sklearn_precisions(prior, kind: str) -> np.ndarray:
    cov = prior.covariance_matrices().numpy()
    if kind == "full":
        prec = np.linalg.inv(cov)
        return 0.5 * (prec + prec.transpose(0, 2, 1))
    if kind == "diag":
        return 1.0 / np.diagonal(cov, axis1=1, axis2=2)
    return 1.0 / cov[:, 0, 0]


def rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


@pytest.mark.parametrize("name", ["full", "diag", "isotropic"])
def test_mixtures_reach_the_sklearn_likelihood_from_the_same_start(name, windows, pc_windows):
    kind = SKLEARN_TYPE[name]
    X = pc_windows if name == "full" else windows
    # The same model: sklearn with reg_covar=0 (plain ML); ours needs a positive floor, 1e-12,
    # and it must never bind (asserted below), so neither regulariser changes the fit
    kw = {"n_components": 4, "reg_covar": 1e-12}
    start = build_prior(name, max_iter=0, **kw).fit(X)  # k-means++ start, no EM step
    ours = build_prior(name, max_iter=1000, tol=1e-10, **kw).fit(X)
    sk = GaussianMixture(
        4,
        covariance_type=kind,
        weights_init=start.weights.numpy(),
        means_init=start.means.numpy(),
        precisions_init=sklearn_precisions(start, kind),
        reg_covar=0.0,
        tol=1e-10,
        max_iter=1000,
        init_params="random_from_data",  # overridden by the three *_init above
    ).fit(X.numpy())
    assert ours.converged_ and sk.converged_
    for p in (start, ours):
        assert torch.linalg.eigvalsh(p.covariance_matrices()).min() > 1e6 * kw["reg_covar"]
    a, b = ours.score(X), sk.score(X.numpy())
    print(
        f"\n{name:<10} ours {a:.9f} ({ours.n_iter_} it)  sklearn GaussianMixture({kind!r}) "
        f"{b:.9f} ({sk.n_iter_} it)  rel {(a - b) / abs(b):+.2e}"
    )
    assert rel(a, b) <= 1e-6


def test_fa_single_component_matches_sklearn_factor_analysis(bvh_windows):
    # BVH windows: every joint has 3 DOF. On the ASF windows 1-DOF joints give exactly collinear
    # columns (Heywood cases) where both FA fits stall in different corners of a flat optimum.
    # The same model: both floor Psi at 1e-12 (sklearn's fixed SMALL, our reg_covar). Different
    # algorithms (our EM on [L, Psi], sklearn's SVD fixed point on Psi) meet at the optimum, so
    # both run to tight tolerances: EM's linear convergence needs ~3500 iterations for 1e-10.
    X = bvh_windows
    ours = build_prior(
        "fa", n_components=1, latent_dim=5, reg_covar=1e-12, tol=1e-10, max_iter=20_000
    )
    ours.fit(X)
    sk = FactorAnalysis(n_components=5, tol=1e-9, max_iter=20_000, svd_method="lapack")
    sk.fit(X.numpy())  # lapack: the exact SVD (the default randomized one is approximate)
    assert ours.converged_ and sk.n_iter_ < 20_000
    a, b = ours.score(X), sk.score(X.numpy())
    print(f"\nfa K=1 ours {a:.9f}  sklearn FactorAnalysis {b:.9f}  rel {(a - b) / abs(b):+.2e}")
    assert rel(a, b) <= 1e-6


@pytest.mark.parametrize("source", ["asf", "bvh"])
def test_ppca_single_component_matches_sklearn_pca(source, windows, bvh_windows):
    X = windows if source == "asf" else bvh_windows
    n = X.shape[0]
    ours = build_prior(
        "ppca", n_components=1, latent_dim=5, reg_covar=1e-12, tol=1e-10, max_iter=2000
    )
    ours.fit(X)
    sk = PCA(n_components=5, svd_solver="full").fit(X.numpy())
    # sklearn's probabilistic PCA uses the unbiased covariance (divides by n - 1); the ML model
    # (ours, Tipping & Bishop) divides by n: rescale its variances to the same model
    sk.explained_variance_ *= (n - 1) / n
    sk.noise_variance_ *= (n - 1) / n
    a, b = ours.score(X), sk.score(X.numpy())
    print(f"\nppca K=1 {source} ours {a:.9f}  sklearn PCA {b:.9f}  rel {(a - b) / abs(b):+.2e}")
    assert rel(a, b) <= 1e-6
    # the ML noise is the mean of the discarded eigenvalues
    assert float(ours.noise[0]) == pytest.approx(sk.noise_variance_, rel=1e-6)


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
