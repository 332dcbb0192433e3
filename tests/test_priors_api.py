"""Public API: registry and Hydra configs, save/load, devices, parameter counts, model selection."""

from __future__ import annotations

import math
import warnings

import pytest
import torch
from omegaconf import OmegaConf
from prior_windows import real_windows

from motionprior.data.paths import config_dir
from motionprior.priors import (
    PRIORS,
    ConvergenceWarning,
    MixturePrior,
    best,
    build_prior,
    format_table,
    load_prior,
    select_model,
)

CONF = config_dir() / "prior"


@pytest.fixture(scope="module")
def windows(data_dir):
    return real_windows(data_dir, stride=2)


@pytest.fixture(scope="module")
def fitted(windows):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return {
            name: build_prior(name, n_components=3, latent_dim=4, max_iter=15).fit(windows)
            for name in PRIORS
        }


def test_registry_names():
    assert PRIORS == ("fa", "ppca", "ksubspaces", "isotropic", "diag", "full")
    for name in PRIORS:
        prior = build_prior(name, n_components=2)
        assert isinstance(prior, MixturePrior) and prior.name == name and not prior.is_fitted


@pytest.mark.parametrize("name", PRIORS)
def test_hydra_config_builds_the_prior(name):
    cfg = OmegaConf.load(CONF / f"{name}.yaml")
    assert cfg.name == name
    prior = build_prior(**cfg)  # name, n_components, latent_dim, reg_covar, tol, max_iter, seed
    assert prior.name == name and prior.n_components == cfg.n_components
    assert (prior.reg_covar, prior.tol, prior.max_iter, prior.seed) == (
        cfg.reg_covar,
        cfg.tol,
        cfg.max_iter,
        cfg.seed,
    )
    if name in ("fa", "ppca", "ksubspaces"):
        assert prior.latent_dim == cfg.latent_dim
    cfg.n_components, cfg.latent_dim = 7, 3  # what `prior.n_components=7 prior.latent_dim=3` does
    prior = build_prior(**OmegaConf.to_container(cfg))
    assert prior.n_components == 7 and getattr(prior, "latent_dim", 3) == 3


@pytest.mark.parametrize("name", PRIORS)
def test_hydra_overrides_select_and_set_the_prior(name):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(str(CONF.parent), version_base="1.3"):
        cfg = compose(overrides=[f"+prior={name}", "prior.n_components=7", "prior.latent_dim=3"])
    prior = build_prior(**cfg.prior)
    assert prior.name == name and prior.n_components == 7
    assert getattr(prior, "latent_dim", 3) == 3


def test_build_prior_rejects_unknown_options_and_names():
    with pytest.raises(TypeError, match="unknown option.*n_component\\b"):
        build_prior("fa", n_component=5)
    with pytest.raises(ValueError, match="unknown prior 'gmm'"):
        build_prior("gmm")
    assert not hasattr(build_prior("diag", latent_dim=5), "latent_dim")  # accepted, ignored


@pytest.mark.parametrize("name", PRIORS)
def test_save_load_round_trip_is_exact(name, fitted, windows, tmp_path):
    prior = fitted[name]
    path = tmp_path / f"{name}.pt"
    prior.save(path)
    loaded = load_prior(path)
    assert type(loaded) is type(prior) and loaded.config() == prior.config()
    assert torch.equal(loaded.log_prob(windows), prior.log_prob(windows))
    assert torch.equal(loaded.log_prob(windows.float()), prior.log_prob(windows.float()))
    assert loaded.history == prior.history and loaded.n_iter_ == prior.n_iter_
    assert loaded.train_loglik_ == prior.train_loglik_
    # the same through a plain state_dict into an unfitted module of the same config
    fresh = build_prior(name, **prior.config())
    fresh.load_state_dict(prior.state_dict())
    assert torch.equal(fresh.log_prob(windows), prior.log_prob(windows))


def test_load_rejects_other_files(tmp_path):
    torch.save({"hello": 1}, tmp_path / "x.pt")
    with pytest.raises(ValueError, match="not a motionprior prior file"):
        load_prior(tmp_path / "x.pt")


@pytest.mark.parametrize("name", PRIORS)
def test_to_device_and_dtype_casts_keep_float64(name, fitted, windows):
    prior = fitted[name]
    ref = prior.log_prob(windows[:10])
    moved = prior.to("cpu").float()  # .float() is ignored: parameters stay float64
    assert all(b.dtype == torch.float64 for b in moved.buffers())
    assert torch.equal(moved.log_prob(windows[:10]), ref)
    if torch.cuda.is_available():
        gpu = prior.to("cuda")
        got = gpu.log_prob(windows[:10].cuda())
        assert got.device.type == "cuda"
        torch.testing.assert_close(got.cpu(), ref, rtol=1e-10, atol=1e-8)
        prior.to("cpu")


@pytest.mark.parametrize("name", PRIORS)
def test_score_bic_and_parameter_counts(name, fitted, windows):
    prior = fitted[name]
    n, d = windows.shape
    k, q = 3, 4
    assert prior.score(windows) == pytest.approx(float(prior.log_prob(windows).mean()), rel=1e-12)
    assert prior.bic(windows) == pytest.approx(
        -2 * n * prior.score(windows) + prior.n_parameters() * math.log(n), rel=1e-12
    )
    lam = d * q - q * (q - 1) // 2
    expected = {
        "fa": (k - 1) + k * d + k * (lam + d),
        "ppca": (k - 1) + k * d + k * (lam + 1),
        "ksubspaces": k * d + k * q * (d - q) + 2,
        "isotropic": (k - 1) + k * d + k,
        "diag": (k - 1) + 2 * k * d,
        "full": (k - 1) + k * d + k * d * (d + 1) // 2,
    }[name]
    assert prior.n_parameters() == expected
    resp = prior.responsibilities(windows)
    assert resp.shape == (n, k)
    torch.testing.assert_close(resp.sum(1), torch.ones(n, dtype=torch.float64))
    assert prior.weights.shape == (k,) and prior.means.shape == (k, d)
    assert prior.covariance_matrices().shape == (k, d, d)


def test_ksubspaces_has_uniform_weights_and_orthonormal_bases(fitted):
    prior = fitted["ksubspaces"]
    assert torch.equal(prior.weights, torch.full((3,), 1 / 3, dtype=torch.float64))
    u = prior.basis
    torch.testing.assert_close(
        u.transpose(1, 2) @ u, torch.eye(4, dtype=torch.float64).expand(3, 4, 4)
    )
    assert prior.sigma2 > 0 and prior.rho2 > 0


def test_select_model_table(windows):
    train, val = windows[::2], windows[1::2]
    rows = select_model(train, val, "ppca", grid_K=[1, 3], grid_d=[2, 4], max_iter=20)
    assert [(r["n_components"], r["latent_dim"]) for r in rows] == [(1, 2), (1, 4), (3, 2), (3, 4)]
    for r in rows:
        assert set(r) >= {"bic", "train_loglik", "val_loglik", "n_parameters", "converged"}
        assert math.isfinite(r["bic"]) and math.isfinite(r["val_loglik"])
    assert best(rows)["val_loglik"] == max(r["val_loglik"] for r in rows)
    assert best(rows, by="bic")["bic"] == min(r["bic"] for r in rows)
    text = format_table(rows)
    assert text.count("\n") == len(rows) and "ppca" in text
    rows = select_model(train, val, "diag", grid_K=[2], max_iter=5)
    assert rows[0]["latent_dim"] is None
