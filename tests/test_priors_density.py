"""log_prob against scipy, exact marginals, gradients, float32, sampling."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from prior_windows import BVH_CLIPS, real_windows
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from motionprior.priors import PRIORS, FullPrior, build_prior

# these tests check densities, not convergence: short fits are fine
pytestmark = pytest.mark.filterwarnings("ignore::motionprior.priors.ConvergenceWarning")


@pytest.fixture(scope="module")
def windows(data_dir):
    return real_windows(data_dir)


@pytest.fixture(scope="module")
def fitted(windows):
    """Every family fitted on the real ASF windows (K = 3, d = 4)."""
    return {
        name: build_prior(name, n_components=3, latent_dim=4, max_iter=30).fit(windows)
        for name in PRIORS
    }


def scipy_mixture_logpdf(prior, X: np.ndarray) -> np.ndarray:
    """log sum_k pi_k N(x | mu_k, Sigma_k) from the prior's public parameters, with scipy."""
    w = prior.weights.numpy()
    mu = prior.means.numpy()
    cov = prior.covariance_matrices().numpy()
    comps = [np.log(w[k]) + multivariate_normal(mu[k], cov[k]).logpdf(X) for k in range(len(w))]
    return logsumexp(np.stack(comps, 1), axis=1)


@pytest.mark.parametrize("name", PRIORS)
def test_log_prob_matches_scipy_on_real_windows(name, fitted, windows):
    prior = fitted[name]
    ours = prior.log_prob(windows).numpy()
    ref = scipy_mixture_logpdf(prior, windows.numpy())
    assert np.max(np.abs(ours - ref) / np.abs(ref)) < 1e-6


@pytest.mark.parametrize("name", ["fa", "ppca", "full"])
def test_log_prob_matches_scipy_on_bvh_windows(name, data_dir):
    X = real_windows(data_dir, BVH_CLIPS, stride=2)
    prior = build_prior(name, n_components=2, latent_dim=3, max_iter=10).fit(X)
    ref = scipy_mixture_logpdf(prior, X.numpy())
    assert np.max(np.abs(prior.log_prob(X).numpy() - ref) / np.abs(ref)) < 1e-6


@pytest.mark.parametrize("name", PRIORS)
def test_marginal_is_the_exact_marginal_mixture(name, fitted, windows):
    prior = fitted[name]
    d = windows.shape[1]
    dims = [*range(d // 2, d), 3, 0]  # the older pose of each window plus two columns, reordered
    marg = prior.marginal(dims)
    assert type(marg) is type(prior) and marg.n_features == len(dims)
    Xs = windows[:, dims].numpy()
    w = prior.weights.numpy()
    mu = prior.means.numpy()[:, dims]
    cov = prior.covariance_matrices().numpy()[:, dims][:, :, dims]
    ref = logsumexp(
        np.stack(
            [np.log(w[k]) + multivariate_normal(mu[k], cov[k]).logpdf(Xs) for k in range(len(w))], 1
        ),
        axis=1,
    )
    ours = marg.log_prob(windows[:, dims]).numpy()
    assert np.max(np.abs(ours - ref) / np.abs(ref)) < 1e-6
    mask = torch.zeros(d, dtype=torch.bool)
    mask[: d // 2] = True
    assert torch.allclose(
        prior.marginal(mask).log_prob(windows[:, : d // 2]),
        prior.marginal(range(d // 2)).log_prob(windows[:, : d // 2]),
    )


@pytest.mark.parametrize("name", PRIORS)
def test_log_prob_gradient_matches_finite_differences(name, windows):
    X = windows[:400, :6].contiguous()
    prior = build_prior(name, n_components=2, latent_dim=2, max_iter=20).fit(X)
    x = X[:5].clone().requires_grad_(True)
    assert torch.autograd.gradcheck(prior.log_prob, (x,), eps=1e-6, atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("name", PRIORS)
def test_float32_input_gives_float32_close_to_float64(name, fitted, windows):
    prior = fitted[name]
    lp64 = prior.log_prob(windows)
    lp32 = prior.log_prob(windows.float())
    assert lp32.dtype == torch.float32 and torch.isfinite(lp32).all()
    # float32 evaluation of an ill-conditioned Sigma (noise at the 1e-6 floor) costs digits
    rel = ((lp32.double() - lp64).abs() / lp64.abs()).max()
    assert rel < 1e-2, rel
    assert prior.weights.dtype == torch.float64  # parameters stay float64


@pytest.mark.parametrize("name", PRIORS)
def test_sample_matches_single_component_moments(name, windows):
    X = windows[:, :5].contiguous()
    prior = build_prior(name, n_components=1, latent_dim=2, max_iter=50).fit(X)
    n = 200_000
    gen = torch.Generator().manual_seed(3)
    S = prior.sample(n, generator=gen)
    assert S.shape == (n, 5) and S.dtype == torch.float64
    cov = prior.covariance_matrices()[0]
    sd = cov.diagonal().sqrt()
    # mean: 5 standard errors; covariance: entries of the correlation matrix within 0.02
    assert ((S.mean(0) - prior.means[0]).abs() / sd).max() < 5.0 / n**0.5
    emp = torch.cov(S.T)
    assert ((emp - cov) / (sd[:, None] * sd[None, :])).abs().max() < 0.02
    # the same generator seed gives the same draws
    assert torch.equal(S, prior.sample(n, generator=torch.Generator().manual_seed(3)))


def test_sample_draws_components_by_weight():
    w = torch.tensor([0.7, 0.2, 0.1], dtype=torch.float64)
    mu = torch.tensor([[0.0, 0.0], [50.0, 0.0], [0.0, 50.0]], dtype=torch.float64)
    prior = FullPrior.from_params(w, mu, torch.eye(2, dtype=torch.float64).expand(3, 2, 2))
    S = prior.sample(100_000, generator=torch.Generator().manual_seed(0))
    frac = (
        torch.stack([(S[:, 0] < 25) & (S[:, 1] < 25), S[:, 0] > 25, S[:, 1] > 25]).double().mean(1)
    )
    assert torch.allclose(frac, w, atol=0.01)


def test_log_prob_accepts_leading_dimensions(fitted, windows):
    prior = fitted["fa"]
    batch = windows[:12].reshape(3, 4, -1)
    assert torch.allclose(prior.log_prob(batch), prior.log_prob(windows[:12]).reshape(3, 4))
    assert prior.log_prob(windows[0]).shape == ()
