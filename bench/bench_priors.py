"""Prior fitting speed and memory: milliseconds per EM iteration of fa / ppca / isotropic / full
beside scikit-learn GaussianMixture (diag, full) on real pose windows, K=50, d=5 (the tables'
fa.yaml sizes and reg_covar); log_prob throughput beside sklearn score_samples; peak RSS of an fa
fit on 1.1M synthetic windows (subprocess).

Data: windows made as the tables' priors are (motionprior.evaluation.prior_cache
.training_windows: canonical motions at conf/data/walking.yaml's fps, window m of
conf/recon/gn.yaml) of every catalog clip (every category: the `whole` database). The tables
take every train_stride-th (4th) window, which gives ~72.5k; to reach issue 14's 100k real
windows the bench takes every 2nd and draws 100,000 of them at random (seeded). None is tiled
or jittered; the figures say how many.

Our EM runs at its default precision="mixed" (float32 E-steps while the measured float32 error
is negligible against the change per iteration, see motionprior/priors/em.py) and, for
comparison, precision="float64".

Per-iteration times (one M-step + one E-step each, tol=0), one fit each: ours from the gaps
between on_iteration callbacks, sklearn from its own verbose=2 per-iteration timings (iteration
1, which includes its initialisation, is skipped); medians over the iterations. Both start from
the same means (sklearn: init_params="random_from_data" + means_init, so no k-means inside).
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
from bench.heldout import CACHE, conf
from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.paths import default_data_root
from motionprior.evaluation.prior_cache import training_windows
from motionprior.features import PoseFeaturizer
from motionprior.priors import ConvergenceWarning, build_prior

REPO = Path(__file__).resolve().parents[1]
FA = conf("prior", "fa")
K, D_LATENT, REG = FA["n_components"], FA["latent_dim"], FA["reg_covar"]


N_WINDOWS = 100_000


def bench_windows(n: int = N_WINDOWS) -> tuple[torch.Tensor, str]:
    """(n, D) float64 real windows of every catalog clip, made as the tables make them, every
    2nd window (the tables' stride 4 gives fewer than 100k), n drawn at random."""
    data = conf("data", "walking")
    fps, stride, m = data["fps"], 2, conf("recon", "gn")["window"]
    cat = Catalog.read(default_data_root())
    motions = load_canonical(cat, cat.clips, fps, CACHE / "motions", progress=False)
    layout = PoseFeaturizer.full(motions[0].skeleton.num_joints)  # the tables' layout
    X = training_windows(motions, layout, window=m, stride=stride)
    total = X.shape[0]
    if total > n:
        X = X[torch.randperm(total, generator=torch.Generator().manual_seed(0))[:n].sort().values]
    what = (
        f"{X.shape[0]:,} real windows (D={X.shape[1]}) of all {len(cat.clips)} catalog clips at "
        f"{fps} Hz, m={m}, drawn at random from the {total:,} of every {stride}nd window (the "
        f"tables take every {data['train_stride']}th; none tiled or jittered)"
    )
    return X.contiguous(), what


def ours_seconds_per_iter(
    name: str, X: torch.Tensor, n_iter: int = 4, **kw
) -> tuple[float, object]:
    """Median seconds per EM iteration (gaps between on_iteration calls) of our `name` prior,
    and the fitted prior."""
    stamps: list[float] = []
    kw = {"reg_covar": REG, **kw}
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
        reg_covar=REG,  # the same size of floor as ours (sklearn adds it, we clamp at it)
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
    print("  1 thread each (torch and sklearn's BLAS), median of the iterations of one fit:")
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


def main(n_windows: int | None = None, memory: bool = True) -> None:
    X, what = bench_windows()
    if n_windows is not None and n_windows < X.shape[0]:  # a reduced check of this module
        X = X[torch.randperm(X.shape[0], generator=torch.Generator().manual_seed(0))[:n_windows]]
        what = f"{n_windows:,} random of the {what}"
    Xn = X.numpy()
    n = X.shape[0]
    print(f"  data: {what}; float64; K={K}, d={D_LATENT}, reg_covar={REG:g}")
    means = build_prior("diag", n_components=K, max_iter=0).fit(X).means.numpy()  # shared start

    threads = torch.get_num_threads()
    sec, naive, sk_diag_model = {}, {}, None
    sec["sk_diag"], naive["sk_diag"], sk_diag_model = sklearn_seconds_per_iter("diag", Xn, means, 6)
    priors = {}
    for name in ("fa", "ppca"):
        sec[name], priors[name] = ours_seconds_per_iter(name, X)
        sec[f"{name}64"] = ours_seconds_per_iter(name, X, precision="float64")[0]
    sec["isotropic"] = ours_seconds_per_iter("isotropic", X)[0]
    sec["full"] = ours_seconds_per_iter("full", X, n_iter=2)[0]
    sec["sk_full"], naive["sk_full"], sk_full_model = sklearn_seconds_per_iter("full", Xn, means, 2)

    print(
        f"  milliseconds per EM iteration at N={n:,}, {threads} threads, median of the "
        "iterations of one fit (lower is better)"
    )
    ms = {k: 1e3 * v for k, v in sec.items()}
    for name in ("fa", "ppca"):
        print(row(f"{name} (mixed) vs sklearn diag", ms[name], ms["sk_diag"], "ms/it", "sk diag"))
        print(
            row(
                f"{name} float64 vs sklearn diag",
                ms[f"{name}64"],
                ms["sk_diag"],
                "ms/it",
                "sk diag",
            )
        )
        print(row(f"{name} (mixed) vs sklearn full", ms[name], ms["sk_full"], "ms/it", "sk full"))
    print(row("isotropic vs sklearn diag", ms["isotropic"], ms["sk_diag"], "ms/it", "sk diag"))
    print(row("full vs sklearn full", ms["full"], ms["sk_full"], "ms/it", "sk full"))
    print(
        f"  sklearn fit time / n_iter_ (its initialisation included): diag "
        f"{1e3 * naive['sk_diag']:.0f} ms/it, full {1e3 * naive['sk_full']:.0f} ms/it"
    )
    for name in ("fa", "ppca"):
        r_diag, r_full = sec[name] / sec["sk_diag"], sec["sk_full"] / sec[name]
        print(
            f"  {name}: {r_diag:.2f}x sklearn diag per iteration (issue 14 target <= 0.5: "
            f"{'met' if r_diag <= 0.5 else 'NOT MET'} on this run), {r_full:.1f}x faster than "
            "sklearn full"
        )

    single_thread_ratios(X, Xn, means)

    print(
        f"  log_prob throughput, {threads} threads (points/s, higher is better): best of 3 runs "
        f"(sklearn full: of 2, on the first {min(n, 20_000):,} windows: its rate does not "
        "depend on N)"
    )
    sk_diag_pps = n / best_time(lambda: sk_diag_model.score_samples(Xn))
    X20 = Xn[:20_000]  # sklearn full: ~10 s per 100k points; the rate does not depend on N
    sk_full_pps = len(X20) / best_time(lambda: sk_full_model.score_samples(X20), repeat=2)
    X32 = X.float()
    for name in ("fa", "ppca"):
        prior = priors[name]
        with torch.no_grad():
            pps = n / best_time(lambda p=prior: p.log_prob(X))
            pps32 = n / best_time(lambda p=prior: p.log_prob(X32))
        print(row(f"{name} log_prob float64 vs sk diag", pps, sk_diag_pps, "pt/s", "sk diag"))
        print(
            row(
                f"{name} log_prob float64 vs sk full (best of 2)",
                pps,
                sk_full_pps,
                "pt/s",
                "sk full",
            )
        )
        print(row(f"{name} log_prob float32 vs sk diag", pps32, sk_diag_pps, "pt/s", "sk diag"))
    print(
        "  (sklearn full scored on the first 20,000 of the windows: its rate does not depend on N)"
    )

    if not memory:
        return
    mem = peak_rss_fit()
    print(
        f"  memory: fa fit (2 EM iterations) on 1,100,000 x 150 float32 SYNTHETIC windows "
        f"(a planted FA mixture, {mem['data_mb']:.0f} MB of data): peak RSS "
        f"{mem['peak_mb']:.0f} MB (after building the data {mem['rss_after_data_mb']:.0f} MB), "
        f"{mem['fit_s']:.1f} s; limit 4096 MB: {'met' if mem['peak_mb'] <= 4096 else 'NOT MET'}"
    )


if __name__ == "__main__":
    import argparse

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--windows", type=int, default=None, help="use this many of the windows")
    p.add_argument("--no-memory", action="store_true", help="skip the 1.1M-window RSS fit")
    a = p.parse_args()
    print(f"machine: {machine()}")
    main(a.windows, not a.no_memory)
