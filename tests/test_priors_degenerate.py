"""Degenerate data: finite parameters and one clear warning, never NaN; bad input raises."""

from __future__ import annotations

import warnings

import pytest
import torch
from prior_windows import real_windows

from motionprior.priors import PRIORS, ConvergenceWarning, PriorWarning, build_prior


@pytest.fixture(scope="module")
def windows(data_dir):
    return real_windows(data_dir, stride=4)  # 310 x 130


def fit_recording(name: str, X: torch.Tensor, **kw) -> tuple[object, list[str]]:
    prior = build_prior(name, **{"n_components": 3, "latent_dim": 2, "max_iter": 20, **kw})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        prior.fit(X)
    msgs = [str(w.message) for w in caught if not issubclass(w.category, ConvergenceWarning)]
    assert all(issubclass(w.category, PriorWarning) for w in caught)
    return prior, msgs


def assert_finite(prior, X: torch.Tensor) -> None:
    for name, buf in prior.named_buffers():
        assert torch.isfinite(buf).all(), name
    assert torch.isfinite(prior.log_prob(X)).all()
    assert all(map(torch.isfinite, map(torch.tensor, prior.history)))
    assert torch.isfinite(prior.covariance_matrices()).all()


@pytest.mark.parametrize("name", PRIORS)
def test_constant_columns(name, windows):
    X = windows.clone()
    X[:, [5, 70]] = 0.25
    prior, msgs = fit_recording(name, X)
    assert_finite(prior, X)
    assert any("constant column" in m and "[5, 70]" in m for m in msgs), msgs


@pytest.mark.parametrize("name", PRIORS)
def test_duplicated_rows(name, windows):
    X = torch.cat([windows, windows[:50].repeat(4, 1)])
    prior, msgs = fit_recording(name, X)
    assert_finite(prior, X)
    assert any("200 duplicated row" in m for m in msgs), msgs


@pytest.mark.parametrize("name", PRIORS)
def test_fewer_samples_than_dimensions(name, windows):
    X = windows[:40]
    prior, msgs = fit_recording(name, X)
    assert_finite(prior, X)
    assert any("N=40 samples < D=130" in m for m in msgs), msgs


@pytest.mark.parametrize("name", PRIORS)
def test_more_components_than_distinct_points(name, windows):
    X = windows[:4].repeat(10, 1)  # 40 rows, 4 distinct
    prior, msgs = fit_recording(name, X, n_components=6)
    assert_finite(prior, X)
    assert any("n_components=6 > 4 distinct points" in m for m in msgs), msgs


@pytest.mark.parametrize("name", PRIORS)
def test_float32_input(name, windows):
    X = windows.float()
    prior, _ = fit_recording(name, X)
    assert_finite(prior, X)
    assert prior.means.dtype == torch.float64
    ref = build_prior(name, n_components=3, latent_dim=2, max_iter=20)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        ref.fit(X.double())
    torch.testing.assert_close(prior.means, ref.means, rtol=0, atol=1e-5)


@pytest.mark.filterwarnings("ignore::motionprior.priors.ConvergenceWarning")
@pytest.mark.parametrize("name", PRIORS)
def test_empty_component_is_reseeded(name, windows):
    far = windows[:3].clone()
    far[2] += 1e3  # nothing is near this mean: it gets no responsibility at all
    prior = build_prior(name, n_components=3, latent_dim=2, max_iter=10)
    with pytest.warns(PriorWarning, match=r"component\(s\) \[2\] empty or collapsed; re-seeded"):
        prior.fit(windows, means_init=far)
    assert_finite(prior, windows)
    assert prior.means[2].abs().max() < 10  # moved back onto the data


@pytest.mark.parametrize("name", PRIORS)
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_nan_or_inf_input_raises(name, bad, windows):
    X = windows.clone()
    X[7, 3] = bad
    kind = "NaN" if bad != bad else "infinite"
    with pytest.raises(ValueError, match=rf"{kind} values \(first at row 7, column 3\)"):
        build_prior(name, n_components=2, latent_dim=2).fit(X)


@pytest.mark.parametrize("name", PRIORS)
def test_wrong_shapes_raise(name, windows):
    prior = build_prior(name, n_components=2, latent_dim=2, max_iter=3)
    with pytest.raises(ValueError, match="2-D"):
        prior.fit(windows[0])
    with pytest.raises(ValueError, match="empty"):
        prior.fit(windows[:0])
    with pytest.raises(RuntimeError, match="not fitted"):
        prior.log_prob(windows)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        prior.fit(windows)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., D=130\)"):
        prior.log_prob(windows[:, :-1])
    with pytest.raises(ValueError, match="D=129 columns"):
        prior.score(windows[:, :-1])
    for dims in ([], [0, 0], [130], [[0, 1]]):
        with pytest.raises(ValueError, match="dims"):
            prior.marginal(dims)


@pytest.mark.parametrize("name", ["fa", "ppca", "ksubspaces"])
def test_latent_dim_must_be_below_D(name, windows):
    with pytest.raises(ValueError, match="latent_dim=130 must be smaller than D=130"):
        build_prior(name, n_components=2, latent_dim=130).fit(windows)


@pytest.mark.parametrize(
    "options",
    [{"n_components": 0}, {"reg_covar": 0.0}, {"tol": -1.0}, {"max_iter": -1}, {"chunk_size": 0}],
)
def test_bad_options_raise(options):
    with pytest.raises(ValueError):
        build_prior("diag", **options)
