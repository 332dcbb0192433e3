"""The EM template shared by every prior: a Gaussian mixture p(x) = sum_k pi_k N(x | mu_k, Sigma_k).

A family (fa.py, ppca.py, ...) supplies the covariance-specific pieces -- the per-component
log-densities of a chunk, the sufficient statistics, the M-step, and its own initialisation from
hard k-means clusters -- and this class supplies the rest: input checks, k-means++ seeding,
chunked E-steps (memory never grows with N*K*D), the convergence test on the relative change of
the mean log-likelihood, `history`, re-seeding of empty or collapsed components, warnings, and the
generic density API (log_prob, responsibilities, score, bic, sample, save).

Fitted parameters live in float64 buffers. `log_prob` works in the input's dtype and device by
casting derived quantities once per (dtype, device) and caching them.

Precision of the fit (`precision="mixed"`, the default): the E-steps (the (n, K ...) GEMMs that
are nearly all of an iteration's cost) run in float32 while that is harmless -- every float32
pass also scores its first chunk in float64, and as soon as the float32 rounding error of the
mean log-likelihood is not 1000x under the change between passes, that pass is redone in
float64 and every later one stays float64. So early, large EM steps take float32's speed and
the convergence test and the fixed point are float64's. Sufficient statistics are accumulated
and every M-step is solved in float64. `precision="float64"` runs every pass in float64.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any, ClassVar

import torch
from torch import nn
from tqdm.auto import tqdm

from motionprior.priors.kmeans import (
    ClusterMoments,
    assign,
    cluster_moments,
    kmeans_plusplus,
    lloyd,
)
from motionprior.priors.validation import (
    ConvergenceWarning,
    DataSummary,
    as_data,
    as_index,
    check_finite,
    chunks,
    summarize,
    warn,
    warn_degenerate,
)

F64 = torch.float64
LOG_2PI = math.log(2.0 * math.pi)
Stats = dict[str, torch.Tensor]
Cache = dict[str, torch.Tensor]
PRECISIONS = ("mixed", "float64")
#: a float32 pass is kept when its rounding error is this far under the change it measures
F32_MARGIN = 1e-3


def _log_floor(dtype: torch.dtype) -> float:
    """Log-ratio under which a mixture term is dropped: e^floor is far below the dtype's eps (so
    dropping it changes no sum) and far above its smallest normal number (no denormals)."""
    info = torch.finfo(dtype)
    return max(math.log(info.eps) - 10.0, math.log(info.tiny) + 1.0)  # float64: -46, float32: -26


def _normalize(lp: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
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


class MixturePrior(nn.Module):
    """Base class of the six priors (see the module docstring); subclasses set `name`.

    After fit: weights (K,), means (K, D), covariance_matrices() (K, D, D); history (mean
    log-likelihood per pass, entry 0 = initialisation; k-subspaces: mean squared residual),
    n_iter_, converged_, train_loglik_. Options: n_components K; reg_covar, the floor on every
    variance (eigenvalue for `full`); tol, on the relative change of history; max_iter (0 = the
    k-means initialisation only); seed (k-means++ and subsampling); chunk_size (rows per
    E-step chunk, default ~8 MB of intermediates); kmeans_iter (Lloyd steps after k-means++);
    init_max_points (rows the initialisation uses at most); precision, "mixed" (float32
    E-steps while harmless, see the module docstring) or "float64".
    """

    name: ClassVar[str] = ""
    #: False when `history` holds an objective to minimise (k-subspaces), not a log-likelihood.
    maximize: ClassVar[bool] = True
    #: whether the initialisation needs full per-cluster scatter matrices (K, D, D).
    init_scatter: ClassVar[bool] = True
    #: buffer names beyond weights_/means_/shift_, set by the family.
    param_names: ClassVar[tuple[str, ...]] = ()

    def __init__(
        self,
        n_components: int = 50,
        *,
        reg_covar: float = 1e-6,
        tol: float = 1e-4,
        max_iter: int = 100,
        seed: int = 0,
        chunk_size: int | None = None,
        kmeans_iter: int = 10,
        init_max_points: int = 100_000,
        precision: str = "mixed",
    ) -> None:
        super().__init__()
        if not (isinstance(n_components, int) and n_components >= 1):
            raise ValueError(f"n_components must be a positive int, got {n_components!r}")
        if not (reg_covar > 0 and math.isfinite(reg_covar)):
            raise ValueError(f"reg_covar must be a positive float, got {reg_covar!r}")
        if not tol >= 0:
            raise ValueError(f"tol must be >= 0, got {tol!r}")
        if not (isinstance(max_iter, int) and max_iter >= 0):
            raise ValueError(f"max_iter must be an int >= 0, got {max_iter!r}")
        if chunk_size is not None and not (isinstance(chunk_size, int) and chunk_size >= 1):
            raise ValueError(f"chunk_size must be None or a positive int, got {chunk_size!r}")
        if not (isinstance(kmeans_iter, int) and kmeans_iter >= 0):
            raise ValueError(f"kmeans_iter must be an int >= 0, got {kmeans_iter!r}")
        if not (isinstance(init_max_points, int) and init_max_points >= 1):
            raise ValueError(f"init_max_points must be a positive int, got {init_max_points!r}")
        if precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
        self.n_components = n_components
        self.reg_covar = float(reg_covar)
        self.tol = float(tol)
        self.max_iter = max_iter
        self.seed = int(seed)
        self.chunk_size = chunk_size
        self.kmeans_iter = kmeans_iter
        self.init_max_points = init_max_points
        self.precision = precision
        for name in ("weights_", "means_", "shift_", *self.param_names):
            self.register_buffer(name, torch.empty(0, dtype=F64))
        self.history: list[float] = []
        self.converged_ = False
        self.n_iter_ = 0
        self.train_loglik_: float | None = None  # mean log-likelihood of the training data
        self._cache: dict[tuple[torch.dtype, torch.device], Cache] = {}

    # ------------------------------------------------------------------ configuration / state
    def config(self) -> dict[str, Any]:
        """Constructor keyword arguments (everything but `name`), as build_prior takes them."""
        return {
            "n_components": self.n_components,
            "reg_covar": self.reg_covar,
            "tol": self.tol,
            "max_iter": self.max_iter,
            "seed": self.seed,
            "chunk_size": self.chunk_size,
            "kmeans_iter": self.kmeans_iter,
            "init_max_points": self.init_max_points,
            "precision": self.precision,
        }

    def extra_repr(self) -> str:
        cfg = ", ".join(f"{k}={v}" for k, v in self.config().items() if v is not None)
        return f"{cfg}, fitted={self.is_fitted}"

    @property
    def is_fitted(self) -> bool:
        return self.weights_.numel() > 0

    @property
    def weights(self) -> torch.Tensor:
        """(K,) mixing weights pi_k, float64."""
        return self.weights_

    @property
    def means(self) -> torch.Tensor:
        """(K, D) component means mu_k, float64."""
        return self.means_

    @property
    def n_features(self) -> int:
        return int(self.means_.shape[-1]) if self.is_fitted else 0

    def _require_fitted(self) -> None:
        if not self.is_fitted:
            raise RuntimeError(
                f"this {self.name} prior is not fitted yet: call fit(X) or load_prior(path)"
            )

    def _set(self, **buffers: torch.Tensor) -> None:
        """Replace buffers (any shape) with float64 copies and drop the cached derived tensors."""
        for name, value in buffers.items():
            self._buffers[name] = value.detach().to(F64).contiguous()
        self._cache.clear()

    def _apply(
        self, fn: Callable[[torch.Tensor], torch.Tensor], recurse: bool = True
    ) -> MixturePrior:
        # .to(device)/.cuda()/.cpu() move the buffers; dtype casts (.float(), .half(), a parent's
        # .to(dtype)) are ignored on purpose: parameters stay float64, log_prob follows its input.
        for name, buf in self._buffers.items():
            if buf is not None:
                device = fn(torch.empty(0, dtype=buf.dtype, device=buf.device)).device
                self._buffers[name] = buf.to(device)
        self._cache.clear()
        return self

    def _load_from_state_dict(
        self, state_dict: dict, prefix: str, *args: Any, **kwargs: Any
    ) -> None:
        # buffers change shape when fitted: resize ours to the incoming ones before the copy
        for name in list(self._buffers):
            key = prefix + name
            if key in state_dict:
                src = state_dict[key]
                self._buffers[name] = torch.empty(src.shape, dtype=F64, device=self.weights_.device)
        self._cache.clear()
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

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

    @classmethod
    def from_params(
        cls, weights: torch.Tensor, means: torch.Tensor, *params: torch.Tensor, **config: Any
    ) -> MixturePrior:
        """A fitted-looking prior from weights (K,), means (K, D) and the family's parameters
        in the order of `param_names` (shapes in the family's docstring)."""
        if len(params) != len(cls.param_names):
            names = ", ".join(n.rstrip("_") for n in cls.param_names)
            raise TypeError(f"{cls.__name__}.from_params takes weights, means, {names}")
        buffers = dict(zip(cls.param_names, params, strict=True))
        p = cls(n_components=int(weights.numel()), **cls._config_from_params(buffers), **config)
        p._set(weights_=weights, means_=means, shift_=torch.zeros_like(means[0]), **buffers)
        return p

    @classmethod
    def _config_from_params(cls, buffers: dict[str, torch.Tensor]) -> dict[str, Any]:
        """Constructor arguments implied by the parameter shapes (e.g. latent_dim)."""
        return {}

    def _covariance_diagonals(self) -> torch.Tensor | None:
        """(K, D) diagonals of the Sigma_k (collapse detection), or None if not applicable."""
        raise NotImplementedError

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

    # ------------------------------------------------------------------ cached evaluation
    def _cached(self, dtype: torch.dtype, device: torch.device) -> Cache:
        key = (dtype, torch.device(device))
        if key not in self._cache:
            base = self._cache.get((F64, self.weights_.device))
            if base is None:
                base = self._precompute()
                base["shift"] = self.shift_
                self._cache[(F64, self.weights_.device)] = base
            self._cache[key] = {k: v.to(device=device, dtype=dtype) for k, v in base.items()}
        return self._cache[key]

    def _chunk(self, n_features: int) -> int:
        if self.chunk_size is not None:
            return self.chunk_size
        # ~2**20 float64 entries (8 MB) per (n, K (d+2) + D) intermediate: cache-sized, and memory
        # stays flat in N
        width = self.n_components * (getattr(self, "latent_dim", 0) + 2) + n_features
        return int(min(8192, max(256, 2**20 // width)))

    def _eval_input(self, X: object) -> tuple[torch.Tensor, tuple[int, ...]]:
        self._require_fitted()
        if isinstance(X, torch.Tensor) and not X.is_floating_point():
            X = X.to(F64)
        if not isinstance(X, torch.Tensor):
            X = torch.as_tensor(X, dtype=F64)
        if X.ndim < 1 or X.shape[-1] != self.n_features:
            raise ValueError(f"X must have shape (..., D={self.n_features}), got {tuple(X.shape)}")
        lead = tuple(X.shape[:-1])
        return X.reshape(-1, self.n_features), lead

    def joint_log_prob(self, X: torch.Tensor) -> torch.Tensor:
        """(N, K) log pi_k + log N(x_n | mu_k, Sigma_k), in X's dtype and device."""
        X, lead = self._eval_input(X)
        c = self._cached(X.dtype, X.device)
        if X.shape[0] == 0:
            return X.new_zeros(*lead, self.n_components)
        out = [
            self._component_log_prob(X[sl] - c["shift"], c)[0] + c["log_weights"]
            for sl in chunks(X.shape[0], self._chunk(X.shape[1]))
        ]
        return torch.cat(out).reshape(*lead, self.n_components)

    def log_prob(self, X: torch.Tensor) -> torch.Tensor:
        """(N,) log-density of the mixture at the rows of X (N, D) (any leading shape (..., D)).

        Differentiable w.r.t. X; computed in X's dtype on X's device. NaN in X propagates (no
        check here: this is the inner loop of MAP reconstruction).
        """
        return _normalize(self.joint_log_prob(X))[0]

    def responsibilities(self, X: torch.Tensor) -> torch.Tensor:
        """(N, K) posterior component probabilities p(k | x_n)."""
        return _normalize(self.joint_log_prob(X))[1]

    def score(self, X: torch.Tensor) -> float:
        """Mean log-likelihood of the rows of X (higher is better; for held-out model selection)."""
        X = as_data(X, n_features=self.n_features)
        check_finite(X)
        return float(self.log_prob(X).to(F64).mean())

    def bic(self, X: torch.Tensor) -> float:
        """Bayesian information criterion -2 log L + p log N (lower is better)."""
        X = as_data(X, n_features=self.n_features)
        n = X.shape[0]
        return -2.0 * n * self.score(X) + self.n_parameters() * math.log(n)

    def sample(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """(n, D) float64 draws from the mixture, on the buffers' device."""
        self._require_fitted()
        w = self.weights_.to(generator.device if generator is not None else "cpu")
        labels = torch.multinomial(w, n, replacement=True, generator=generator)
        return self._sample_given(labels, generator).to(self.weights_.device)

    def _randn(self, shape: tuple[int, ...], gen: torch.Generator | None) -> torch.Tensor:
        device = gen.device if gen is not None else torch.device("cpu")
        return torch.randn(shape, generator=gen, dtype=F64, device=device).to(self.weights_.device)

    def marginal(self, dims: object) -> MixturePrior:
        """Exact marginal over the columns `dims` (ints or a boolean mask): same family, same K."""
        self._require_fitted()
        idx = as_index(dims, self.n_features).to(self.weights_.device)
        out = type(self)(**self.config())
        out._set(
            weights_=self.weights_,
            means_=self.means_[:, idx],
            shift_=self.shift_[idx],
            **self._marginal_buffers(idx),
        )
        out.converged_, out.n_iter_ = self.converged_, self.n_iter_
        return out.to(self.weights_.device)

    def save(self, path: str) -> None:
        """Write config + buffers + history to `path` (torch.save); load with load_prior."""
        from motionprior.priors.io import save_prior

        save_prior(self, path)

    # ------------------------------------------------------------------ fitting
    def fit(
        self,
        X: torch.Tensor,
        *,
        means_init: torch.Tensor | None = None,
        verbose: bool = False,
        on_iteration: Callable[[int, float], None] | None = None,
    ) -> MixturePrior:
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
            total += _normalize(lpk + c["log_weights"])[0].sum()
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
            lse, resp = _normalize(lpk + c["log_weights"])
            self._accumulate(stats, x, resp, extra, c)
            total += lse.sum(dtype=F64)
            worst.update(-lse, sl.start)
            if dtype != F64 and sl.start == 0:
                x64 = X[sl].to(F64) - c64["shift"]
                ref = _normalize(self._component_log_prob(x64, c64)[0] + c64["log_weights"])[0]
                err = float((lse.to(F64) - ref).abs().mean())
        return float(total) / X.shape[0], stats, worst, err

    def _update(self, stats: Stats, worst: _Worst, X: torch.Tensor) -> bool:
        """M-step, then re-seed empty/collapsed components; returns whether any was re-seeded."""
        n = X.shape[0]
        counts = stats["counts"]
        active = counts > 1e-8
        c = self._cached(F64, X.device)
        self._m_step(stats, c, active)
        self._update_weights(counts, n)
        self._cache.clear()
        bad = counts < 1.0  # fewer than one point's worth of responsibility: empty
        diag = self._covariance_diagonals()
        if diag is not None:  # collapsed: every variance down at the floor (identical points)
            bad |= diag.amax(1) <= 2.0 * self.reg_covar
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
