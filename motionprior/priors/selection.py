"""Choose K (and d) from data: fit a grid, report BIC on the training set and the held-out mean
log-likelihood."""

from __future__ import annotations

import time
import warnings
from collections.abc import Iterable, Sequence
from typing import Any

import torch

from motionprior.priors.inputs import ConvergenceWarning
from motionprior.priors.registry import build_prior


def select_model(
    X_train: torch.Tensor,
    X_val: torch.Tensor,
    name: str,
    grid_K: Iterable[int],
    grid_d: Iterable[int | None] = (None,),
    **options: Any,
) -> list[dict[str, Any]]:
    """Fit `name` for every (K, d) in grid_K x grid_d (d ignored by priors without a latent
    space) and return one row per fit: name, n_components, latent_dim, n_parameters, bic,
    train_loglik, val_loglik, n_iter, converged, seconds. Pick with `best(rows)`."""
    rows = []
    d_values = list(grid_d)
    for k in grid_K:
        for d in d_values:
            opts = dict(options, n_components=int(k))
            if d is not None:
                opts["latent_dim"] = int(d)
            prior = build_prior(name, **opts)
            t = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)  # reported in the row instead
                prior.fit(X_train)
            rows.append(
                {
                    "name": name,
                    "n_components": int(k),
                    "latent_dim": getattr(prior, "latent_dim", None),
                    "n_parameters": prior.n_parameters(),
                    "bic": prior.bic(X_train),
                    "train_loglik": prior.score(X_train),
                    "val_loglik": prior.score(X_val),
                    "n_iter": prior.n_iter_,
                    "converged": prior.converged_,
                    "seconds": time.perf_counter() - t,
                }
            )
    return rows


def best(rows: Sequence[dict[str, Any]], by: str = "val_loglik") -> dict[str, Any]:
    """The row with the highest val_loglik (by="val_loglik") or the lowest BIC (by="bic")."""
    if by == "bic":
        return min(rows, key=lambda r: r["bic"])
    if by == "val_loglik":
        return max(rows, key=lambda r: r["val_loglik"])
    raise ValueError(f"by must be 'val_loglik' or 'bic', got {by!r}")


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """Fixed-width text table of select_model rows."""
    head = (
        f"{'prior':<11}{'K':>4}{'d':>4}{'params':>9}{'BIC':>15}"
        f"{'train ll':>11}{'val ll':>11}{'iter':>6}"
    )
    lines = [head]
    for r in rows:
        d = "-" if r["latent_dim"] is None else str(r["latent_dim"])
        lines.append(
            f"{r['name']:<11}{r['n_components']:>4}{d:>4}{r['n_parameters']:>9}{r['bic']:>15.1f}"
            f"{r['train_loglik']:>11.3f}{r['val_loglik']:>11.3f}{r['n_iter']:>6}"
        )
    return "\n".join(lines)
