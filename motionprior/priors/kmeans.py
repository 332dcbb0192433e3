"""k-means++ seeding, a few Lloyd steps and per-cluster moments: every prior's initialisation."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from motionprior.priors.inputs import chunks


def sq_dist(X: torch.Tensor, C: torch.Tensor) -> torch.Tensor:
    """(n, K) squared Euclidean distances between rows of X (n, D) and C (K, D), clamped at 0."""
    d2 = (X * X).sum(1, keepdim=True) - 2.0 * (X @ C.T) + (C * C).sum(1)
    return d2.clamp_min_(0.0)


def assign(X: torch.Tensor, C: torch.Tensor, chunk: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Nearest centre of each row: labels (n,) long and squared distances (n,)."""
    labels, dist = [], []
    for sl in chunks(X.shape[0], chunk):
        d2 = sq_dist(X[sl], C)
        v, i = d2.min(1)
        labels.append(i)
        dist.append(v)
    return torch.cat(labels), torch.cat(dist)


def _draw(weights: torch.Tensor, gen: torch.Generator) -> int:
    """Index drawn with probability proportional to `weights` (n,) >= 0 (no size cap)."""
    cdf = torch.cumsum(weights, 0)
    u = torch.rand((), generator=gen, dtype=torch.float64).item() * cdf[-1].item()
    return min(
        int(torch.searchsorted(cdf, torch.tensor([u], dtype=cdf.dtype, device=cdf.device))),
        weights.numel() - 1,
    )


def _sq_dist_to(X: torch.Tensor, c: torch.Tensor, chunk: int = 4096) -> torch.Tensor:
    """(n,) exact squared distances |x - c|^2 (differences, so duplicates give exactly 0), in
    row chunks: a cache-sized temporary instead of a fresh (n, D) one per call."""
    return torch.cat([(X[sl] - c).square_().sum(1) for sl in chunks(X.shape[0], chunk)])


def kmeans_plusplus(X: torch.Tensor, k: int, gen: torch.Generator) -> tuple[torch.Tensor, bool]:
    """k-means++ seeds (Arthur & Vassilvitskii 2007): (k, D) rows of X, and whether X ran out of
    distinct points (every remaining squared distance was 0, so later seeds are drawn uniformly)."""
    n = X.shape[0]
    first = int(torch.randint(n, (), generator=gen))
    centres = [X[first]]
    d2 = _sq_dist_to(X, X[first])
    exhausted = False
    for _ in range(1, k):
        if float(d2.sum()) > 0.0:
            i = _draw(d2, gen)
        else:
            exhausted = True
            i = int(torch.randint(n, (), generator=gen))
        centres.append(X[i])
        d2 = torch.minimum(d2, _sq_dist_to(X, X[i]))
    return torch.stack(centres), exhausted


def lloyd(X: torch.Tensor, C: torch.Tensor, n_iter: int, chunk: int) -> torch.Tensor:
    """At most n_iter Lloyd steps from centres C (k, D); empty centres move to far rows."""
    k = C.shape[0]
    C = C.clone()
    prev = None
    for _ in range(n_iter):
        labels, dist = assign(X, C, chunk)
        if prev is not None and torch.equal(labels, prev):
            break
        prev = labels
        counts = torch.bincount(labels, minlength=k).to(X.dtype)
        sums = torch.zeros_like(C).index_add_(0, labels, X)
        full = counts > 0
        C[full] = sums[full] / counts[full, None]
        for j in (~full).nonzero().flatten().tolist():
            far = int(dist.argmax())
            C[j] = X[far]
            dist[far] = 0.0
    return C


@dataclass
class ClusterMoments:
    """Hard-cluster statistics: counts (K,), means (K, D), covs (K, D, D) or None, vars (K, D)."""

    counts: torch.Tensor
    means: torch.Tensor
    covs: torch.Tensor | None
    vars: torch.Tensor


def cluster_moments(
    X: torch.Tensor,
    labels: torch.Tensor,
    centres: torch.Tensor,
    fallback_var: torch.Tensor,
    scatter: bool,
) -> ClusterMoments:
    """Per-cluster count, mean and (co)variance of X (n, D) under `labels`.

    A cluster with one point gets the data's diagonal variance `fallback_var` (D,) (nothing can be
    estimated from one point). An empty cluster (its centre duplicates another's, which happens
    when K exceeds the distinct points) copies the moments of the occupied cluster nearest to its
    centre and shares that cluster's count with it, so the copies stay finite and identical.
    """
    k, d = centres.shape
    counts = torch.bincount(labels, minlength=k).to(X.dtype)
    means = centres.clone()
    vars_ = fallback_var.expand(k, d).clone()
    covs = torch.diag_embed(vars_) if scatter else None
    for j in (counts > 0).nonzero().flatten().tolist():
        xj = X[labels == j]
        means[j] = xj.mean(0)
        if xj.shape[0] < 2:
            continue
        xc = xj - means[j]
        if scatter:
            covs[j] = xc.T @ xc / xj.shape[0]
            vars_[j] = torch.diagonal(covs[j])
        else:
            vars_[j] = (xc * xc).mean(0)
    empty = (counts == 0).nonzero().flatten()
    if empty.numel():
        occupied = (counts > 0).nonzero().flatten()
        near = occupied[sq_dist(centres[empty], centres[occupied]).argmin(1)]
        group = torch.bincount(near, minlength=k).to(X.dtype) + 1.0
        share = counts / group
        for j, src in zip(empty.tolist(), near.tolist(), strict=True):
            means[j], vars_[j] = means[src], vars_[src]
            if scatter:
                covs[j] = covs[src]
            counts[j] = share[src]
        counts[near] = share[near]
    return ClusterMoments(counts=counts, means=means, covs=covs, vars=vars_)
