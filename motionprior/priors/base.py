"""MixturePrior: the fitted density every prior is, p(x) = sum_k pi_k N(x | mu_k, Sigma_k).

It holds the configuration and the float64 buffers and gives the density API (log_prob,
joint_log_prob, responsibilities, score, bic, sample, marginal, save); fitting comes from the EM
template (em.py) and the covariance-specific pieces from each family's module.

Fitted parameters live in float64 buffers. `log_prob` works in the input's dtype and device by
casting derived quantities once per (dtype, device) and caching them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import torch
from torch import nn

from motionprior.priors.em import F64, PRECISIONS, Cache, EMTemplate, Stats, normalize
from motionprior.priors.fileformat import save_prior
from motionprior.priors.inputs import as_data, as_index, check_finite, chunks

LOG_2PI = math.log(2.0 * math.pi)

__all__ = ["F64", "LOG_2PI", "Cache", "MixturePrior", "Stats"]


class MixturePrior(EMTemplate, nn.Module):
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
        return normalize(self.joint_log_prob(X))[0]

    def responsibilities(self, X: torch.Tensor) -> torch.Tensor:
        """(N, K) posterior component probabilities p(k | x_n)."""
        return normalize(self.joint_log_prob(X))[1]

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
        save_prior(self, path)
