"""Checks on what the priors are given and one-pass data summaries: shapes and finiteness of X,
column index sets, row chunks, and the warnings (PriorWarning, ConvergenceWarning) they raise."""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import torch


class PriorWarning(UserWarning):
    """Something about the data or the fit the user should know (one line: what was done)."""


class ConvergenceWarning(PriorWarning):
    """EM stopped at max_iter before the relative change fell under tol."""


def warn(message: str) -> None:
    """Emit a PriorWarning pointing at the caller of the public method (fit, marginal, ...)."""
    warnings.warn(message, PriorWarning, stacklevel=4)


def chunks(n: int, size: int) -> Iterator[slice]:
    """Consecutive slices of at most `size` rows covering range(n)."""
    for start in range(0, n, size):
        yield slice(start, min(start + size, n))


def as_data(X: object, *, name: str = "X", n_features: int | None = None) -> torch.Tensor:
    """X as a floating (N, D) tensor (no copy if it is one); ValueError on a bad shape."""
    if isinstance(X, np.ndarray):
        X = torch.from_numpy(X)
    if not isinstance(X, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor or numpy array, got {type(X).__name__}")
    if X.ndim != 2:
        raise ValueError(f"{name} must be 2-D (N, D), got shape {tuple(X.shape)}")
    if X.shape[0] == 0 or X.shape[1] == 0:
        raise ValueError(f"{name} is empty: shape {tuple(X.shape)}")
    if n_features is not None and X.shape[1] != n_features:
        raise ValueError(f"{name} has D={X.shape[1]} columns but the prior has D={n_features}")
    if not X.is_floating_point():
        X = X.to(torch.float64)
    return X


def check_finite(X: torch.Tensor, *, name: str = "X", chunk: int = 65536) -> None:
    """Raise ValueError naming the first NaN or infinite entry of X (in chunks: no N x D mask)."""
    for sl in chunks(X.shape[0], chunk):
        bad = ~torch.isfinite(X[sl])
        if bad.any():
            row, col = (int(v) for v in bad.nonzero()[0])
            value = float(X[sl.start + row, col])
            kind = "NaN" if math.isnan(value) else "infinite"
            raise ValueError(
                f"{name} contains {kind} values (first at row {sl.start + row}, column {col}); "
                "remove or impute them first"
            )


@dataclass
class DataSummary:
    """Column statistics of the training data, from one chunked float64 pass.

    mean, var: (D,) float64; constant: indices of columns whose values never change;
    n_distinct: number of distinct rows (by a random-projection hash, exact duplicates collide).
    """

    n: int
    mean: torch.Tensor
    var: torch.Tensor
    constant: list[int]
    n_distinct: int


def summarize(X: torch.Tensor, *, chunk: int = 65536) -> DataSummary:
    """Check X is finite and compute its DataSummary in one chunked pass (float64 accumulators)."""
    check_finite(X, chunk=chunk)
    n, d = X.shape
    dev = X.device
    ref = X[0].to(torch.float64)  # offset against cancellation in the sums of squares
    s1 = torch.zeros(d, dtype=torch.float64, device=dev)
    s2 = torch.zeros(d, dtype=torch.float64, device=dev)
    lo = torch.full((d,), math.inf, dtype=torch.float64, device=dev)
    hi = torch.full((d,), -math.inf, dtype=torch.float64, device=dev)
    gen = torch.Generator().manual_seed(12345)
    proj = torch.randn(d, generator=gen, dtype=torch.float64).to(dev)
    hashes = []
    for sl in chunks(n, chunk):
        x = X[sl].to(torch.float64)
        lo = torch.minimum(lo, x.amin(0))
        hi = torch.maximum(hi, x.amax(0))
        hashes.append((x * proj).sum(1))
        x = x - ref
        s1 += x.sum(0)
        s2 += (x * x).sum(0)
    m = s1 / n
    var = (s2 / n - m * m).clamp_min(0.0)
    constant = (hi == lo).nonzero().flatten().tolist()
    n_distinct = int(torch.unique(torch.cat(hashes)).numel())
    return DataSummary(n=n, mean=m + ref, var=var, constant=constant, n_distinct=n_distinct)


def warn_degenerate(summary: DataSummary, n_components: int, reg_covar: float, label: str) -> None:
    """One warning per degenerate feature of the data, each saying what the fit does about it."""
    n, d = summary.n, summary.mean.numel()
    if summary.constant:
        cols = summary.constant
        shown = ", ".join(map(str, cols[:8])) + (", ..." if len(cols) > 8 else "")
        warn(
            f"{label}: {len(cols)} constant column(s) [{shown}]: their variance is held at "
            f"reg_covar={reg_covar:g}"
        )
    if n < d:
        warn(
            f"{label}: N={n} samples < D={d} dimensions: covariances are rank-deficient and "
            f"kept positive definite by the reg_covar={reg_covar:g} floor"
        )
    if summary.n_distinct < n:
        warn(
            f"{label}: {n - summary.n_distinct} duplicated row(s) ({summary.n_distinct} distinct "
            f"of {n}): a component that collapses onto identical rows is re-seeded or held at "
            "reg_covar"
        )
    if n_components > summary.n_distinct:
        warn(
            f"{label}: n_components={n_components} > {summary.n_distinct} distinct points: "
            "the extra components start as copies that share the points of the one they duplicate"
        )


def as_index(dims: object, n_features: int) -> torch.Tensor:
    """`dims` (ints, a range/slice, or a boolean mask of length D) as a LongTensor of columns."""
    if isinstance(dims, slice):
        idx = torch.arange(n_features)[dims]
    else:
        idx = torch.as_tensor(np.asarray(dims) if not isinstance(dims, torch.Tensor) else dims)
        if idx.dtype == torch.bool:
            if idx.shape != (n_features,):
                raise ValueError(
                    f"boolean dims must have length D={n_features}, got {tuple(idx.shape)}"
                )
            idx = idx.nonzero().flatten()
        elif idx.is_floating_point() or idx.ndim != 1:
            raise ValueError(
                "dims must be a 1-D sequence of integer column indices or a boolean mask"
            )
    idx = idx.to(torch.long).cpu()
    if idx.numel() == 0:
        raise ValueError("dims is empty: a marginal needs at least one dimension")
    if (idx < -n_features).any() or (idx >= n_features).any():
        raise ValueError(f"dims out of range for D={n_features}: {idx.tolist()}")
    idx = idx % n_features
    if torch.unique(idx).numel() != idx.numel():
        raise ValueError(f"dims has repeated entries: {idx.tolist()}")
    return idx
