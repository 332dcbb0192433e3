"""Memory requirements: peak RSS of an fa fit on 1.1M windows (slow), and (fast) that the E-step
only ever sees one chunk of rows. Speed is measured by bench/bench_priors.py, never asserted."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import pytest
from prior_windows import real_windows

from motionprior.priors import ConvergenceWarning, build_prior

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the bench package (repo root)
from bench.bench_priors import peak_rss_fit  # noqa: E402


@pytest.mark.parametrize("name", ["fa", "ppca", "full", "ksubspaces"])
def test_estep_sees_one_chunk_at_a_time(name, data_dir, monkeypatch):
    """Intermediates are (chunk, K, d)-sized whatever N is: no (N, K, D) tensor is formed."""
    X = real_windows(data_dir, stride=4)  # 310 rows: 5 chunks of at most 64
    prior = build_prior(name, n_components=4, latent_dim=3, max_iter=2, chunk_size=64)
    seen = []
    cls = type(prior)
    for method in ("_component_log_prob", "_residuals"):  # _residuals: the k-subspaces pass
        if hasattr(cls, method):
            orig = getattr(cls, method)

            def spy(self, x, c, orig=orig):
                seen.append(x.shape[0])
                return orig(self, x, c)

            monkeypatch.setattr(cls, method, spy)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        prior.fit(X)
        prior.log_prob(X)
    assert seen and max(seen) <= 64


@pytest.mark.slow
def test_fit_on_1_1_million_windows_stays_under_4_gb():
    mem = peak_rss_fit(n=1_100_000, d=150)
    print(f"\n1.1M x 150 float32 fa fit: peak RSS {mem['peak_mb']:.0f} MB, {mem['fit_s']:.0f} s")
    assert mem["peak_mb"] <= 4096
    assert mem["peak_mb"] - mem["rss_after_data_mb"] < 1024  # the fit adds < 1 GB on 630 MB data
