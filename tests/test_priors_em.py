"""The EM template: monotone likelihood, determinism, convergence, callbacks, nested constraints."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch
from prior_windows import BVH_CLIPS, real_windows

from motionprior.priors import PRIORS, ConvergenceWarning, PriorWarning, build_prior


@pytest.fixture(scope="module")
def windows(data_dir):
    return real_windows(data_dir)


def six_joint_coordinates(windows: torch.Tensor) -> torch.Tensor:
    """The first 6 pose coordinates of x_t and of x_{t-1} (D = 12): low enough that the
    components overlap, so EM has soft responsibilities to work with."""
    half = windows.shape[1] // 2
    return windows[:, [*range(6), *range(half, half + 6)]].contiguous()


@pytest.mark.parametrize("low_dim", [False, True], ids=["D130", "D12"])
@pytest.mark.parametrize("name", PRIORS)
def test_em_never_decreases_the_likelihood_on_real_windows(name, low_dim, windows):
    X = six_joint_coordinates(windows) if low_dim else windows
    prior = build_prior(name, n_components=4, latent_dim=3, tol=0.0, max_iter=60)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PriorWarning)  # no re-seeding may hide a decrease
        warnings.simplefilter("ignore", ConvergenceWarning)
        prior.fit(X)
    h = np.asarray(prior.history)
    assert len(h) == prior.n_iter_ + 1 and np.isfinite(h).all()
    step = np.diff(h) if prior.maximize else -np.diff(h)  # k-subspaces: residual never rises
    assert step.min() >= -1e-9 * np.abs(h).max(), step.min()
    if prior.maximize:
        assert prior.history[-1] == pytest.approx(prior.score(X), rel=1e-12)
    assert prior.train_loglik_ == pytest.approx(prior.score(X), rel=1e-12)
    if low_dim:  # there, every family has work to do after the k-means start
        assert step.sum() > 1e-3 * np.abs(h[0])


@pytest.mark.parametrize("name", PRIORS)
def test_same_seed_gives_identical_fit(name, windows):
    kw = {"n_components": 3, "latent_dim": 3, "max_iter": 5, "tol": 0.0}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        a = build_prior(name, seed=7, **kw).fit(windows)
        b = build_prior(name, seed=7, **kw).fit(windows)
        c = build_prior(name, seed=8, **kw).fit(windows)
    assert a.history == b.history
    for (na, ta), (_, tb) in zip(a.named_buffers(), b.named_buffers(), strict=True):
        assert torch.equal(ta, tb), na
    assert not torch.equal(a.means, c.means)


@pytest.mark.parametrize("name", ["fa", "full", "ksubspaces"])
def test_chunking_does_not_change_the_fit(name, windows):
    # float64 passes: the chunk size only reorders float64 sums (float32 rounding would differ)
    kw = {"n_components": 3, "latent_dim": 3, "max_iter": 4, "tol": 0.0, "precision": "float64"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        a = build_prior(name, **kw).fit(windows)
        b = build_prior(name, chunk_size=97, **kw).fit(windows)
    np.testing.assert_allclose(a.history, b.history, rtol=1e-11)
    torch.testing.assert_close(a.log_prob(windows), b.log_prob(windows), rtol=1e-9, atol=1e-9)


def test_converges_and_stops_on_relative_change(windows):
    prior = build_prior("diag", n_components=3, tol=1e-6, max_iter=500).fit(windows)
    assert prior.converged_ and prior.n_iter_ < 500
    h = prior.history
    assert abs(h[-1] - h[-2]) <= 1e-6 * abs(h[-2])
    assert all(abs(b - a) > 1e-6 * abs(a) for a, b in zip(h[:-2], h[1:-1], strict=True))


def test_max_iter_warns_and_zero_iterations_is_the_initialisation(windows):
    with pytest.warns(ConvergenceWarning, match="max_iter=2"):
        build_prior("fa", n_components=2, latent_dim=2, tol=0.0, max_iter=2).fit(windows)
    p0 = build_prior("fa", n_components=2, latent_dim=2, max_iter=0).fit(windows)
    assert len(p0.history) == 1 and p0.n_iter_ == 0 and not p0.converged_


def test_on_iteration_callback_and_progress_bar(windows, capsys):
    seen = []
    prior = build_prior("ppca", n_components=2, latent_dim=2, max_iter=50).fit(
        windows, verbose=True, on_iteration=lambda it, v: seen.append((it, v))
    )
    # a pass re-scored in float64 (mixed precision) is reported again: the last report counts
    assert sorted({it for it, _ in seen}) == list(range(len(prior.history)))
    assert [dict(seen)[it] for it in range(len(prior.history))] == prior.history
    err = capsys.readouterr().err
    assert "fit ppca" in err and "loglik" in err


def test_means_init_is_used(windows):
    means = windows[[0, 500, 1000]]
    prior = build_prior("diag", n_components=3, max_iter=0).fit(windows, means_init=means)
    assert torch.equal(prior.means, means)
    with pytest.raises(ValueError, match="means_init"):
        build_prior("diag", n_components=3).fit(windows, means_init=means[:2])


@pytest.mark.parametrize("source", ["asf", "bvh"])
def test_nested_constraints_order_the_training_likelihood(source, windows, data_dir):
    """full >= fa >= ppca >= isotropic at the same K: each constraint set contains the next."""
    if source == "bvh":
        windows = real_windows(data_dir, BVH_CLIPS)
    k = 4
    ll = {}
    for name in ("full", "fa", "ppca", "ksubspaces", "diag", "isotropic"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            prior = build_prior(name, n_components=k, latent_dim=5, max_iter=200, tol=1e-6)
            prior.fit(windows)
        ll[name] = prior.score(windows)
    print(
        f"\ntraining mean log-likelihood, real {source.upper()} windows N={len(windows)} "
        f"D={windows.shape[1]}, K={k}, d=5:"
    )
    for name, v in ll.items():
        print(f"  {name:<11} {v:10.3f}")
    assert ll["full"] >= ll["fa"] >= ll["ppca"] >= ll["isotropic"]
    assert ll["fa"] >= ll["diag"] >= ll["isotropic"]


@pytest.mark.parametrize("name", ["fa", "ppca", "diag", "full"])
def test_mixed_precision_reaches_the_float64_fit(name, windows):
    """float32 E-steps while harmless, float64 after: the same fixed point as an all-float64
    fit from the same start (real windows, the tables' reg_covar), to the tolerance."""
    kw = {"n_components": 4, "latent_dim": 3, "reg_covar": 3e-2, "tol": 1e-9, "max_iter": 500}
    a = build_prior(name, precision="float64", **kw).fit(windows)
    b = build_prior(name, **kw).fit(windows)
    assert a.converged_ and b.converged_
    print(f"\n{name}: float64 {a.train_loglik_:.9f} mixed {b.train_loglik_:.9f}")
    assert b.train_loglik_ == pytest.approx(a.train_loglik_, rel=1e-7)
    assert b.train_loglik_ == pytest.approx(b.score(windows), rel=1e-12)
    torch.testing.assert_close(b.means, a.means, rtol=0, atol=1e-3)
    torch.testing.assert_close(b.log_prob(windows), a.log_prob(windows), rtol=1e-5, atol=1e-4)
