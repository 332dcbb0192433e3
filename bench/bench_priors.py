"""Prior fitting speed and memory: seconds per EM iteration of fa / ppca / isotropic / full beside
scikit-learn GaussianMixture (diag, full) on ~100k real pose windows, K=50, d=5; log_prob
throughput beside sklearn score_samples; peak RSS of an fa fit on 1.1M windows (subprocess).

Per-iteration times (one M-step + one E-step each, tol=0): ours from the gaps between
on_iteration callbacks, sklearn from its own verbose=2 per-iteration timings (iteration 1, which
includes its initialisation, is skipped); medians over the iterations, and for fa / ppca / sklearn
diag the best of two interleaved rounds, since other jobs may share the cores. Both start from the
same means (sklearn: init_params="random_from_data" + means_init, so no k-means inside). The
brief's cruder figure, sklearn fit time / n_iter_ (its initialisation included), is printed too.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from bench.common import machine, row, timeit
from motionprior.paths import default_data_root
from motionprior.priors import ConvergenceWarning, build_prior

REPO = Path(__file__).resolve().parents[1]
K, D_LATENT, N_BENCH = 50, 5, 100_000


def bench_windows(n: int = N_BENCH, seed: int = 0) -> tuple[torch.Tensor, str]:
    """(n, D) float64 real windows [x_t, x_{t-1}] of every cmu-asf clip in catalog.csv, tiled
    with 1 %-of-std Gaussian jitter on the copies when the clips have fewer than n windows."""
    sys.path.insert(0, str(REPO / "tests"))
    from prior_windows import catalog_clips, real_windows

    data = default_data_root()
    clips = catalog_clips(data, "cmu-asf")
    X = real_windows(data, clips)
    reps = -(-n // X.shape[0])
    gen = torch.Generator().manual_seed(seed)
    sd = X.std(0)
    tiles = [X] + [
        X + 0.01 * sd * torch.randn(X.shape, generator=gen, dtype=X.dtype) for _ in range(reps - 1)
    ]
    out = torch.cat(tiles)[torch.randperm(reps * X.shape[0], generator=gen)[:n]].contiguous()
    what = f"{X.shape[0]} real windows from {len(clips)} cmu-asf clips, D={X.shape[1]}" + (
        f", tiled x{reps} with 1%-std jitter to N={n}" if reps > 1 else ""
    )
    return out, what


def ours_seconds_per_iter(
    name: str, X: torch.Tensor, n_iter: int = 4, **kw
) -> tuple[float, object]:
    """Median seconds per EM iteration (gaps between on_iteration calls) of our `name` prior,
    and the fitted prior."""
    stamps: list[float] = []
    prior = build_prior(name, n_components=K, latent_dim=D_LATENT, tol=0.0, max_iter=n_iter, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        prior.fit(X, on_iteration=lambda it, v: stamps.append(time.perf_counter()))
    return float(np.median(np.diff(stamps))), prior


def sklearn_seconds_per_iter(
    kind: str, X: np.ndarray, means: np.ndarray, n_iter: int
) -> tuple[float, float, object]:
    """sklearn GaussianMixture(kind) from `means`, tol=0: (median seconds per iteration from its
    own verbose=2 timings, skipping iteration 1 which includes the initialisation; fit time /
    n_iter_; the fitted model)."""
    from sklearn.mixture import GaussianMixture

    model = GaussianMixture(
        K,
        covariance_type=kind,
        max_iter=n_iter,
        tol=0.0,
        means_init=means,
        init_params="random_from_data",
        random_state=0,
        verbose=2,
        verbose_interval=1,
    )
    log = io.StringIO()
    t = time.perf_counter()
    with warnings.catch_warnings(), contextlib.redirect_stdout(log):
        warnings.simplefilter("ignore")
        model.fit(X)
    total = time.perf_counter() - t
    laps = [float(v) for v in re.findall(r"Iteration \d+\s+time lapse ([0-9.]+)s", log.getvalue())]
    return float(np.median(laps[1:])), total / model.n_iter_, model


def best_time(fn: Callable[[], object], repeat: int = 3) -> float:
    """Fastest of `repeat` runs after a warm-up: the least disturbed by other jobs on the cores."""
    return min(timeit(fn, repeat=1, warmup=1 if i == 0 else 0) for i in range(repeat))


def single_thread_ratios(X: torch.Tensor, Xn: np.ndarray, means: np.ndarray) -> None:
    """fa / ppca against sklearn diag with one thread each (torch and BLAS): a 2-thread
    parallel region stalls whenever another job holds a core, one thread does not."""
    from threadpoolctl import threadpool_limits

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with threadpool_limits(limits=1):
            sk = sklearn_seconds_per_iter("diag", Xn, means, 5)[0]
            fa = ours_seconds_per_iter("fa", X)[0]
            ppca = ours_seconds_per_iter("ppca", X)[0]
    finally:
        torch.set_num_threads(threads)
    print("  1 thread each (insensitive to other jobs on the cores):")
    print(row("fa vs sklearn diag, 1 thread", 1e3 * fa, 1e3 * sk, "ms/it", "sk diag"))
    print(row("ppca vs sklearn diag, 1 thread", 1e3 * ppca, 1e3 * sk, "ms/it", "sk diag"))


MEMORY_SCRIPT = r"""
import json, resource, sys, time, warnings
import torch
from motionprior.priors import build_prior
n, d, k, q = (int(v) for v in sys.argv[1:5])
gen = torch.Generator().manual_seed(0)
centres = 3.0 * torch.randn(k, d, generator=gen)
basis = torch.randn(k, d, q, generator=gen)
X = torch.empty(n, d, dtype=torch.float32)
for s in range(0, n, 65536):  # synthetic windows: a planted FA mixture, built in chunks
    m = min(65536, n - s)
    lab = torch.randint(k, (m,), generator=gen)
    z = torch.randn(m, q, 1, generator=gen)
    X[s : s + m] = centres[lab] + (basis[lab] @ z)[:, :, 0] + 0.3 * torch.randn(m, d, generator=gen)
rss_data = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
t = time.perf_counter()
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    p = build_prior("fa", n_components=k, latent_dim=q, max_iter=2, tol=0.0).fit(X)
fit_s = time.perf_counter() - t
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"rss_after_data_mb": rss_data, "peak_mb": peak, "fit_s": fit_s,
                  "data_mb": X.numel() * 4 / 2**20, "loglik": p.history[-1]}))
"""


def peak_rss_fit(n: int = 1_100_000, d: int = 150, k: int = K, q: int = D_LATENT) -> dict:
    """Fit fa (2 EM iterations) on n x d float32 synthetic windows in a fresh interpreter and
    return its peak RSS (ru_maxrss, MB), the RSS after building the data, and the fit time."""
    out = subprocess.run(
        [sys.executable, "-c", MEMORY_SCRIPT, str(n), str(d), str(k), str(q)],
        capture_output=True,
        text=True,
        check=True,
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    load0 = os.getloadavg()[0]
    X, what = bench_windows()
    Xn = X.numpy()
    print(f"  data: {what}; float64; K={K}, d={D_LATENT}")
    means = build_prior("diag", n_components=K, max_iter=0).fit(X).means.numpy()  # shared start

    t: dict[str, list[float]] = {"sk_diag": [], "sk_diag_naive": [], "fa": [], "ppca": []}
    priors = {}
    for _ in range(2):  # interleaved rounds, best of each
        sec, naive, sk_diag_model = sklearn_seconds_per_iter("diag", Xn, means, 6)
        t["sk_diag"].append(sec)
        t["sk_diag_naive"].append(naive)
        for name in ("fa", "ppca"):
            sec, priors[name] = ours_seconds_per_iter(name, X)
            t[name].append(sec)
    best = {k: min(v) for k, v in t.items()}
    best["isotropic"] = ours_seconds_per_iter("isotropic", X)[0]
    best["full"] = ours_seconds_per_iter("full", X, n_iter=2)[0]
    best["sk_full"], best["sk_full_naive"], sk_full_model = sklearn_seconds_per_iter(
        "full", Xn, means, 2
    )

    print("  milliseconds per EM iteration (lower is better)")
    ms = {k: 1e3 * v for k, v in best.items()}
    for name in ("fa", "ppca"):
        print(row(f"{name} vs sklearn diag", ms[name], ms["sk_diag"], "ms/it", "sk diag"))
        print(row(f"{name} vs sklearn full", ms[name], ms["sk_full"], "ms/it", "sk full"))
    print(row("isotropic vs sklearn diag", ms["isotropic"], ms["sk_diag"], "ms/it", "sk diag"))
    print(row("full vs sklearn full", ms["full"], ms["sk_full"], "ms/it", "sk full"))
    print(
        f"  sklearn fit time / n_iter_ (its initialisation included): diag "
        f"{ms['sk_diag_naive']:.0f} ms/it, full {ms['sk_full_naive']:.0f} ms/it"
    )
    for name in ("fa", "ppca"):
        r_diag, r_full = best[name] / best["sk_diag"], best["sk_full"] / best[name]
        ok = r_diag <= 1.5 and r_full >= 5.0
        print(
            f"  {name}: {r_diag:.2f}x sklearn diag (need <= 1.5), {r_full:.1f}x faster than "
            f"sklearn full (need >= 5): {'OK' if ok else 'NOT MET'}"
        )

    single_thread_ratios(X, Xn, means)

    print("  log_prob throughput (points/s, best of 3, higher is better)")
    sk_diag_pps = len(Xn) / best_time(lambda: sk_diag_model.score_samples(Xn))
    X20 = Xn[:20_000]  # sklearn full: ~10 s per 100k points; the rate does not depend on N
    sk_full_pps = len(X20) / best_time(lambda: sk_full_model.score_samples(X20), repeat=2)
    X32 = X.float()
    for name in ("fa", "ppca"):
        prior = priors[name]
        with torch.no_grad():
            pps = len(X) / best_time(lambda p=prior: p.log_prob(X))
            pps32 = len(X) / best_time(lambda p=prior: p.log_prob(X32))
        print(row(f"{name} log_prob float64 vs sk diag", pps, sk_diag_pps, "pt/s", "sk diag"))
        print(row(f"{name} log_prob float64 vs sk full", pps, sk_full_pps, "pt/s", "sk full"))
        print(row(f"{name} log_prob float32 vs sk diag", pps32, sk_diag_pps, "pt/s", "sk diag"))

    mem = peak_rss_fit()
    print(
        f"  memory: fa fit (2 EM iterations) on 1,100,000 x 150 float32 synthetic windows "
        f"({mem['data_mb']:.0f} MB of data): peak RSS {mem['peak_mb']:.0f} MB "
        f"(after building the data {mem['rss_after_data_mb']:.0f} MB), {mem['fit_s']:.1f} s; "
        f"limit 4096 MB: {'OK' if mem['peak_mb'] <= 4096 else 'NOT MET'}"
    )
    print(
        f"  1-min load average before the bench: {load0:.2f} (other jobs on the cores skew timings)"
    )


if __name__ == "__main__":
    print(f"machine: {machine()}")
    main()
