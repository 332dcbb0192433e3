"""The EM template every prior fits with: a Gaussian mixture p(x) = sum_k pi_k N(x | mu_k, Sigma_k).

A family (fa.py, ppca.py, ...) supplies the covariance-specific hooks declared here -- the
per-component log-densities of a chunk, the sufficient statistics, the M-step, and its own
initialisation from hard k-means clusters -- and EMTemplate supplies the rest: input checks,
k-means++ seeding, chunked E-steps (memory never grows with N*K*D), the convergence test on the
relative change of the mean log-likelihood, `history`, re-seeding of empty or collapsed
components and warnings. The density API (log_prob, score, sample, save ...) is base.py's.

Precision of the fit (`precision="mixed"`, the default): the E-steps (the (n, K ...) GEMMs that
are nearly all of an iteration's cost) run in float32 while that is harmless -- every float32
pass also scores its first chunk in float64, and as soon as the float32 rounding error of the
mean log-likelihood is not 1000x under the change between passes, the previous parameters are
re-scored in float64 and every later pass stays float64. So early, large EM steps take float32's
speed and the convergence test and the fixed point are float64's. Sufficient statistics are
accumulated and every M-step is solved in float64. `precision="float64"` runs every pass in
float64. The first pass (the initialisation's score) is always float64.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any, ClassVar

import torch
from tqdm.auto import tqdm

from motionprior.priors.inputs import (
    ConvergenceWarning,
    DataSummary,
    as_data,
    chunks,
    summarize,
    warn,
    warn_degenerate,
)
from motionprior.priors.kmeans import (
    ClusterMoments,
    assign,
    cluster_moments,
    kmeans_plusplus,
    lloyd,
)

F64 = torch.float64
Stats = dict[str, torch.Tensor]
Cache = dict[str, torch.Tensor]
PRECISIONS = ("mixed", "float64")
#: a float32 pass is kept when its rounding error is this far under the change it measures
F32_MARGIN = 1e-3
#: a component is collapsed (its points near-identical) when the mean per-feature variance of its
#: points about its mean, before the reg_covar floor, is under this fraction of the data's mean
#: per-feature variance: ~1e3 x the rounding of float32 statistics, and ~1e4 under the smallest
#: healthy component seen at the tables' settings (tests/test_em_collapse.py)
COLLAPSE_RTOL = 1e-5


def scatter_spread(counts: torch.Tensor, s1: torch.Tensor, sq: torch.Tensor) -> torch.Tensor:
    """(K,) mean per-feature variance about the weighted means, from counts (K,), sum r x (K, D)
    and sum r |x|^2 (K,): (sq / n_k - |s1 / n_k|^2) / D (~0 for identical points)."""
    nk = counts.clamp_min(1e-300)
    mt = s1 / nk[:, None]
    return (sq / nk - (mt * mt).sum(1)) / s1.shape[1]


def _log_floor(dtype: torch.dtype) -> float:
    """Log-ratio under which a mixture term is dropped: e^floor is far below the dtype's eps (so
    dropping it changes no sum) and far above its smallest normal number (no denormals)."""
    info = torch.finfo(dtype)
    return max(math.log(info.eps) - 10.0, math.log(info.tiny) + 1.0)  # float64: -46, float32: -26


def normalize(lp: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """logsumexp over the last dim of joint log-probs lp (..., K) and the responsibilities, with a
    single exp; differentiable. Terms more than |_log_floor| nats under the row maximum are set
    to exactly 0: torch.logsumexp / softmax would underflow them into denormals, which make exp
    and every later multiply 10-100x slower on x86."""
    floor = _log_floor(lp.dtype)
    top = lp.detach().amax(-1, keepdim=True)
    rel = lp - top
    e = torch.exp(rel.clamp_min(floor)).masked_fill(rel < floor, 0.0)
    total = e.sum(-1, keepdim=True)
    return (top + total.log()).squeeze(-1), e / total


class _Worst:
    """The `k` rows with the largest `badness` seen so far (candidates for re-seeding)."""

    def __init__(self, k: int) -> None:
        self.k = k
        self.values: torch.Tensor | None = None
        self.rows: torch.Tensor | None = None

    def update(self, badness: torch.Tensor, offset: int) -> None:
        v, i = torch.topk(badness.detach(), min(self.k, badness.numel()))
        i = i + offset
        if self.values is not None:
            v, i = torch.cat([self.values, v]), torch.cat([self.rows, i])
            v, j = torch.topk(v, min(self.k, v.numel()))
            i = i[j]
        self.values, self.rows = v, i


class EMTemplate:
    """EM for the mixture priors, mixed into MixturePrior (base.py): `fit` and the hooks a
    family implements. Relies on MixturePrior's configuration attributes, buffers, `_set`,
    `_cached` and `_chunk`."""

    name: ClassVar[str] = ""
    #: False when `history` holds an objective to minimise (k-subspaces), not a log-likelihood.
    maximize: ClassVar[bool] = True
    #: whether the initialisation needs full per-cluster scatter matrices (K, D, D).
    init_scatter: ClassVar[bool] = True
    #: buffer names beyond weights_/means_/shift_, set by the family.
    param_names: ClassVar[tuple[str, ...]] = ()

    # ------------------------------------------------------------------ family hooks
    def _check_dims(self, n_features: int) -> None:
        """Raise ValueError if this configuration cannot model D = n_features."""

    def _precompute(self) -> Cache:
        """Float64 tensors the E-step needs (on the buffers' device); must include 'log_weights'."""
        raise NotImplementedError

    def _component_log_prob(self, x: torch.Tensor, c: Cache) -> tuple[torch.Tensor, Any]:
        """log N(x | mu_k, Sigma_k): (n, K) for centred rows x (n, D) = X - shift_, plus an `extra`
        (intermediates the statistics reuse, e.g. x**2 or the latent coordinates)."""
        raise NotImplementedError

    def _new_stats(self, n_features: int, device: torch.device) -> Stats:
        raise NotImplementedError

    def _accumulate(
        self, s: Stats, x: torch.Tensor, resp: torch.Tensor, extra: Any, c: Cache
    ) -> None:
        """Add one chunk's sufficient statistics (float64) given responsibilities resp (n, K)."""
        raise NotImplementedError

    def _m_step(self, s: Stats, c: Cache, active: torch.Tensor) -> None:
        """Update the components where `active` (K,) holds; the others keep their parameters."""
        raise NotImplementedError

    def _init_from_moments(self, m: ClusterMoments) -> None:
        """Set the family's parameters (not weights) from hard-cluster moments (centred coords)."""
        raise NotImplementedError

    def _copy_component(self, src: int, dst: int) -> None:
        """Copy the covariance parameters of component src into dst (used for re-seeding);
        parameters without a leading (K,) axis are shared and stay as they are."""
        k = self.n_components
        rows = {}
        for name in self.param_names:
            value = self._buffers[name]
            if value.dim() and value.shape[0] == k:
                rows[name] = value.clone()
                rows[name][dst] = value[src]
        self._set(**rows)

    def _set_components(self, active: torch.Tensor, **new: torch.Tensor) -> None:
        """Set (K, ...) buffers from an M-step, keeping the old rows where `active` is false."""
        keep = ~active
        for name, value in new.items():
            value[keep] = self._buffers[name][keep]
        self._set(**new)

    def _raw_spread(self, s: Stats, c: Cache) -> torch.Tensor | None:
        """(K,) mean per-feature variance of each component's points about its new mean, before
        the reg_covar floor (trace of the weighted scatter / D; collapse detection), or None
        where the family has no such test. Called before the M-step (c: its float64 cache)."""
        return None

    def covariance_matrices(self) -> torch.Tensor:
        """(K, D, D) dense Sigma_k, float64 (for checks on small D)."""
        raise NotImplementedError

    def n_parameters(self) -> int:
        """Number of free parameters (weights, means, covariances), as BIC counts them."""
        raise NotImplementedError

    def _sample_given(self, labels: torch.Tensor, gen: torch.Generator | None) -> torch.Tensor:
        """(n, D) float64 draws, row i from component labels[i]."""
        raise NotImplementedError

    def _marginal_buffers(self, idx: torch.Tensor) -> dict[str, torch.Tensor]:
        """The family's buffers of the exact marginal over the columns idx."""
        raise NotImplementedError

    def _update_weights(self, counts: torch.Tensor, n: int) -> None:
        eps = 10.0 * torch.finfo(F64).eps  # keeps log pi_k finite when a component empties
        self._set(weights_=(counts + eps) / (n + eps * counts.numel()))

    def _finish(self, s: Stats, n: int) -> None:
        """Hook after the last pass (k-subspaces sets its noise variances here)."""

    # ------------------------------------------------------------------ fitting
    def fit(
        self,
        X: torch.Tensor,
        *,
        means_init: torch.Tensor | None = None,
        verbose: bool = False,
        on_iteration: Callable[[int, float], None] | None = None,
    ) -> EMTemplate:
        """Fit by EM on the rows of X (N, D) (float32/float64, any device); returns self.

        means_init: optional (K, D) starting means (skips k-means++); verbose: tqdm progress bar;
        on_iteration(it, value): called after every pass, it = 0 for the initial parameters, where
        value is the mean log-likelihood (k-subspaces: its mean squared residual). Afterwards
        `history` holds those values, `n_iter_` the EM iterations run, `converged_` whether the
        relative change fell under tol, and `train_loglik_` the training mean log-likelihood of
        the final parameters in float64 (for every family, k-subspaces included). Under mixed
        precision the pass where float32 stops is re-scored in float64 and reported again.
        """
        X = as_data(X)
        n, d = X.shape
        self._check_dims(d)
        summary = summarize(X)
        warn_degenerate(summary, self.n_components, self.reg_covar, self.name)
        chunk = self._chunk(d)
        self._set(shift_=summary.mean)
        self._data_var = float(summary.var.mean())
        gen = torch.Generator().manual_seed(self.seed)
        self._initialize(X, summary, gen, means_init, chunk)
        self.history, self.converged_ = [], False
        self._reseeded: set[int] = set()
        self._dtype = torch.float32 if self.precision == "mixed" else F64
        value, stats, worst = self._checked_pass(X, chunk, None)
        self._record(0, value, on_iteration)
        bar = tqdm(total=self.max_iter, desc=f"fit {self.name}", disable=not verbose, leave=False)
        for it in range(1, self.max_iter + 1):
            before = (dict(self._buffers), set(self._reseeded))  # _set replaces, never mutates
            reseeded = self._update(stats, worst, X)
            new, stats, worst = self._checked_pass(X, chunk, value)
            if self._switched:  # score the previous parameters in float64 too, then step again
                self._buffers.update(before[0])
                self._reseeded = before[1]
                self._cache.clear()
                value, stats, worst, _ = self._pass(X, chunk, F64)
                self.history[-1] = value
                if on_iteration is not None:  # reported again, now in float64
                    on_iteration(it - 1, value)
                reseeded = self._update(stats, worst, X)
                new, stats, worst, _ = self._pass(X, chunk, F64)
            self._record(it, new, on_iteration)
            bar.update(1)
            bar.set_postfix({"loglik" if self.maximize else "residual": f"{new:.6g}"})
            if not reseeded and abs(new - value) <= self.tol * max(abs(value), 1e-300):
                self.converged_ = True
                break
            value = new
        bar.close()
        self.n_iter_ = len(self.history) - 1
        if not self.converged_ and self.max_iter > 0:
            rel = abs(self.history[-1] - self.history[-2]) / max(abs(self.history[-2]), 1e-300)
            warnings.warn(
                f"{self.name}: EM stopped at max_iter={self.max_iter} before converging "
                f"(last relative change {rel:.2e} > tol={self.tol:g}); raise max_iter or tol",
                ConvergenceWarning,
                stacklevel=2,
            )
        self._finish(stats, n)
        if self.maximize and self._dtype == F64:
            self.train_loglik_ = self.history[-1]
        else:  # history is another objective, or float32's: score the final density in float64
            self.train_loglik_ = self._pass_loglik(X, chunk)
        return self

    def _checked_pass(self, X: torch.Tensor, chunk: int, previous: float | None) -> tuple:
        """One E-step. The first (previous=None, the initialisation's score) is float64; a later
        one runs in the current precision, and a float32 pass whose rounding error (per row, from
        its first chunk scored in both precisions) is not F32_MARGIN under the change from
        `previous` ends float32: it is flagged (`_switched`) so that fit re-scores the previous
        parameters in float64 before stepping on, and every later pass is float64."""
        self._switched = False
        if previous is None:
            return self._pass(X, chunk, F64)[:3]
        value, stats, worst, err = self._pass(X, chunk, self._dtype)
        if self._dtype != F64 and not err <= F32_MARGIN * abs(value - previous):
            self._dtype = F64
            self._switched = True
        return value, stats, worst

    def _pass_loglik(self, X: torch.Tensor, chunk: int) -> float:
        c = self._cached(F64, X.device)
        total = torch.zeros((), dtype=F64, device=X.device)
        for sl in chunks(X.shape[0], chunk):
            lpk, _ = self._component_log_prob(X[sl].to(F64) - c["shift"], c)
            total += normalize(lpk + c["log_weights"])[0].sum()
        return float(total) / X.shape[0]

    def _record(self, it: int, value: float, cb: Callable[[int, float], None] | None) -> None:
        if not math.isfinite(value):
            raise FloatingPointError(f"{self.name}: non-finite objective {value} at iteration {it}")
        self.history.append(value)
        if cb is not None:
            cb(it, value)

    def _initialize(
        self,
        X: torch.Tensor,
        summary: DataSummary,
        gen: torch.Generator,
        means_init: torch.Tensor | None,
        chunk: int,
    ) -> None:
        """k-means++ and Lloyd on (a subsample of) X, then the family's parameters from them."""
        n, d = X.shape
        k = self.n_components
        if n > self.init_max_points:
            rows = torch.randperm(n, generator=gen)[: self.init_max_points].sort().values
            sub = X[rows.to(X.device)]
        else:
            sub = X
        sub = sub.to(F64) - self.shift_
        if means_init is None:
            centres, _ = kmeans_plusplus(sub, k, gen)
            centres = lloyd(sub, centres, self.kmeans_iter, chunk)
        else:
            means_init = as_data(means_init, name="means_init", n_features=d).to(sub)
            centres = means_init
            if centres.shape[0] != k:
                raise ValueError(
                    f"means_init must have shape ({k}, {d}), got {tuple(centres.shape)}"
                )
            if not torch.isfinite(centres).all():
                raise ValueError("means_init contains NaN or infinite values")
            centres = centres - self.shift_
        labels, _ = assign(sub, centres, chunk)
        var = summary.var.clamp_min(self.reg_covar)
        moments = cluster_moments(sub, labels, centres, var, scatter=self.init_scatter)
        if means_init is not None:
            moments.means = centres  # as scikit-learn: the given means, the clusters' spreads
        self._init_from_moments(moments)
        self._set(means_=moments.means + self.shift_ if means_init is None else means_init)
        self._update_weights(moments.counts * (n / sub.shape[0]), n)

    def _pass(
        self, X: torch.Tensor, chunk: int, dtype: torch.dtype = F64
    ) -> tuple[float, Stats, _Worst, float]:
        """One E-step over X in chunks, computed in `dtype`: (mean log-likelihood, float64
        statistics, worst rows, rounding error of the mean per row: 0 in float64, else the
        first chunk's mean |float32 - float64| log-likelihood)."""
        c64 = self._cached(F64, X.device)
        c = self._cached(dtype, X.device)
        stats = self._new_stats(X.shape[1], X.device)
        total = torch.zeros((), dtype=F64, device=X.device)
        worst = _Worst(self.n_components)
        err = 0.0
        for sl in chunks(X.shape[0], chunk):
            x = (X[sl] - c64["shift"]).to(dtype)  # centred in float64, then cast
            lpk, extra = self._component_log_prob(x, c)
            lse, resp = normalize(lpk + c["log_weights"])
            self._accumulate(stats, x, resp, extra, c)
            total += lse.sum(dtype=F64)
            worst.update(-lse, sl.start)
            if dtype != F64 and sl.start == 0:
                x64 = X[sl].to(F64) - c64["shift"]
                ref = normalize(self._component_log_prob(x64, c64)[0] + c64["log_weights"])[0]
                err = float((lse.to(F64) - ref).abs().mean())
        return float(total) / X.shape[0], stats, worst, err

    def _update(self, stats: Stats, worst: _Worst, X: torch.Tensor) -> bool:
        """M-step, then re-seed empty/collapsed components; returns whether any was re-seeded."""
        n = X.shape[0]
        counts = stats["counts"]
        active = counts > 1e-8
        c = self._cached(F64, X.device)
        spread = self._raw_spread(stats, c)
        self._m_step(stats, c, active)
        self._update_weights(counts, n)
        self._cache.clear()
        bad = counts < 1.0  # fewer than one point's worth of responsibility: empty
        if spread is not None:  # collapsed: its points (near-)identical, before any floor. Not
            # "variances at the floor": a healthy component may have less spread than reg_covar
            bad |= spread <= COLLAPSE_RTOL * self._data_var
        if not bad.any():
            return False
        return self._reseed(bad.nonzero().flatten().tolist(), counts, worst, X)

    def _reseed(self, bad: list[int], counts: torch.Tensor, worst: _Worst, X: torch.Tensor) -> bool:
        """Move each bad component onto one of the worst-explained rows, with the covariance of the
        heaviest component and one point's weight. Each component is re-seeded at most once per
        fit (one that empties again is kept as it is: finite, variances at the floor), so this
        cannot cycle; rows that already sit on a mean are skipped."""
        bad = [j for j in bad if j not in self._reseeded]
        if not bad:
            return False
        n = X.shape[0]
        good = counts.clone()
        good[bad] = -1.0
        src = int(good.argmax())
        done, rows = [], []
        candidates = worst.rows.tolist() if worst.rows is not None else []
        for j in bad:
            while candidates:
                r = candidates.pop(0)
                x = X[r].to(F64)
                if float(((self.means_ - x) ** 2).sum(1).min()) > 0.0:
                    break
            else:
                break
            self._copy_component(src, j)
            means = self.means_.clone()
            means[j] = x
            w = self.weights_.clone()
            w[j] = 1.0 / n
            self._set(means_=means, weights_=w / w.sum())
            done.append(j)
            rows.append(r)
        self._reseeded.update(bad)
        left = sorted(set(bad) - set(done))
        if left:
            warn(
                f"{self.name}: component(s) {left} are empty or collapsed but no other point is "
                "left to re-seed them at; kept as they are (variances held at reg_covar)"
            )
        if done:
            warn(
                f"{self.name}: iteration {len(self.history)}: component(s) {done} empty or "
                f"collapsed; re-seeded at the worst-explained row(s) {rows} with component "
                f"{src}'s covariance"
            )
        return bool(done)
