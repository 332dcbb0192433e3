"""Planted parameters are recovered: synthetic FA / PPCA / k-subspaces mixtures."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.linalg import subspace_angles

from motionprior.priors import build_prior

K, D, d, N = 3, 24, 3, 30_000


def planted(noise: str, seed: int = 0):
    """Weights, means (K, D), loadings (K, D, d), noise (K, D), and N samples of the mixture."""
    gen = np.random.default_rng(seed)
    w = np.array([0.5, 0.3, 0.2])
    mu = gen.normal(scale=6.0, size=(K, D))  # well separated: the labels are not the question
    lam = gen.normal(size=(K, D, d)) * np.array([1.0, 0.7, 0.5])  # column norms ~5, 3.4, 2.4
    if noise == "diag":
        psi = gen.uniform(0.05, 0.5, size=(K, D))
    else:
        psi = np.repeat(gen.uniform(0.1, 0.4, size=(K, 1)), D, axis=1)
    lab = gen.choice(K, size=N, p=w)
    z = gen.normal(size=(N, d))
    X = mu[lab] + np.einsum("nij,nj->ni", lam[lab], z) + gen.normal(size=(N, D)) * np.sqrt(psi[lab])
    return w, mu, lam, psi, torch.from_numpy(X)


def match(fitted_means: np.ndarray, true_means: np.ndarray) -> np.ndarray:
    """order[k] = fitted component closest to true component k (a permutation, checked)."""
    order = np.array([np.argmin(((fitted_means - m) ** 2).sum(1)) for m in true_means])
    assert sorted(order) == list(range(K))
    return order


@pytest.mark.parametrize("name", ["fa", "ppca"])
def test_planted_mixture_is_recovered(name):
    w, mu, lam, psi, X = planted("diag" if name == "fa" else "iso")
    prior = build_prior(name, n_components=K, latent_dim=d, tol=1e-7, max_iter=500).fit(X)
    order = match(prior.means.numpy(), mu)
    got_w = prior.weights.numpy()[order]
    got_lam = prior.loadings.numpy()[order]
    got_noise = prior.noise.numpy()[order]
    for k in range(K):
        n_k = w[k] * N
        # means within 5 standard errors of the component's spread; weights within 0.01
        sd = np.sqrt(np.diag(lam[k] @ lam[k].T) + psi[k])
        assert np.abs(prior.means.numpy()[order[k]] - mu[k]).max() < (5 * sd / np.sqrt(n_k)).max()
        assert abs(got_w[k] - w[k]) < 0.01
        # loadings: span within 3 degrees (rotation of the latent space is not identifiable),
        # and the same L L^T within 5 % (Frobenius)
        angle = np.degrees(subspace_angles(got_lam[k], lam[k]).max())
        assert angle < 3.0, (k, angle)
        llt, ref = got_lam[k] @ got_lam[k].T, lam[k] @ lam[k].T
        assert np.linalg.norm(llt - ref) < 0.05 * np.linalg.norm(ref)
        # noise variances within 10 % each (FA: per dimension; PPCA: the single sigma^2)
        true_noise = psi[k] if name == "fa" else psi[k, 0]
        np.testing.assert_allclose(got_noise[k], true_noise, rtol=0.10)


def test_planted_subspaces_are_recovered_by_ksubspaces():
    gen = np.random.default_rng(1)
    basis = np.stack([np.linalg.qr(gen.normal(size=(D, d)))[0] for _ in range(K)])
    mu = gen.normal(scale=5.0, size=(K, D))
    sigma, rho = 0.05, 2.0
    lab = gen.integers(K, size=N)
    X = mu[lab] + rho * np.einsum("nij,nj->ni", basis[lab], gen.normal(size=(N, d)))
    X = torch.from_numpy(X + sigma * gen.normal(size=(N, D)))
    prior = build_prior("ksubspaces", n_components=K, latent_dim=d, tol=1e-8).fit(X)
    order = match(prior.means.numpy(), mu)
    for k in range(K):
        u = prior.basis.numpy()[order[k]]
        np.testing.assert_allclose(u.T @ u, np.eye(d), atol=1e-10)  # orthonormal
        assert np.degrees(subspace_angles(u, basis[k]).max()) < 1.0
    # ML given the assignment: sigma^2 is the residual variance, rho^2 the in-subspace one
    assert prior.sigma2 == pytest.approx(sigma**2, rel=0.05)
    assert prior.rho2 == pytest.approx(rho**2, rel=0.05)
