"""Speed and memory requirements (slow): fa / ppca per-iteration time against scikit-learn, peak
RSS on 1.1M windows, and (fast) that the E-step only ever sees one chunk of rows."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import pytest
import torch
from prior_windows import real_windows

from motionprior.priors import ConvergenceWarning, build_prior

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the bench package (repo root)
from bench.bench_priors import (  # noqa: E402
    bench_windows,
    ours_seconds_per_iter,
    peak_rss_fit,
    sklearn_seconds_per_iter,
)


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


@pytest.fixture
def one_thread_each():
    """torch and the BLAS behind sklearn on one thread: a 2-thread parallel region stalls
    whenever another job holds a core (CI machines run other work), one thread does not, and
    both sides get the same share of the machine. `make bench` prints the 2-thread figures."""
    from threadpoolctl import threadpool_limits

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    with threadpool_limits(limits=1):
        yield
    torch.set_num_threads(threads)


@pytest.mark.slow
def test_fa_ppca_iteration_speed_against_sklearn(one_thread_each):
    """<= 1.5x sklearn GaussianMixture(diag) and >= 5x faster than (full), per EM iteration,
    one thread each. Best of two interleaved rounds, since other jobs may share the cores."""
    X, _ = bench_windows(100_000)
    Xn = X.numpy()
    means = build_prior("diag", n_components=50, max_iter=0).fit(X).means.numpy()
    t = {"sk_diag": [], "fa": [], "ppca": []}
    for _ in range(2):
        t["sk_diag"].append(sklearn_seconds_per_iter("diag", Xn, means, 5)[0])
        t["fa"].append(ours_seconds_per_iter("fa", X)[0])
        t["ppca"].append(ours_seconds_per_iter("ppca", X)[0])
    best = {k: min(v) for k, v in t.items()}
    # sklearn full costs ~20 s per iteration at N=100k; per-iteration cost is linear in N for
    # both, so that ratio is measured on 20k of the same windows
    X20 = X[:20_000].contiguous()
    sk_full = sklearn_seconds_per_iter("full", X20.numpy(), means, 3)[0]
    fa20 = ours_seconds_per_iter("fa", X20)[0]
    ppca20 = ours_seconds_per_iter("ppca", X20)[0]
    print(
        f"\nper EM iteration, N=100k: fa {best['fa']:.3f} s, ppca {best['ppca']:.3f} s, "
        f"sklearn diag {best['sk_diag']:.3f} s; N=20k: fa {fa20:.3f} s, ppca {ppca20:.3f} s, "
        f"sklearn full {sk_full:.3f} s"
    )
    assert best["fa"] <= 1.5 * best["sk_diag"]
    assert best["ppca"] <= 1.5 * best["sk_diag"]
    assert sk_full >= 5.0 * fa20 and sk_full >= 5.0 * ppca20


@pytest.mark.slow
def test_fit_on_1_1_million_windows_stays_under_4_gb():
    mem = peak_rss_fit(n=1_100_000, d=150)
    print(f"\n1.1M x 150 float32 fa fit: peak RSS {mem['peak_mb']:.0f} MB, {mem['fit_s']:.0f} s")
    assert mem["peak_mb"] <= 4096
    assert mem["peak_mb"] - mem["rss_after_data_mb"] < 1024  # the fit adds < 1 GB on 630 MB data
