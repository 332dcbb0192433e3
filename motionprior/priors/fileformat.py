"""The prior file: one torch.save dict holding the family name, its config, the float64 buffers
and the fit history (no pickled code), and optionally `meta`: what the prior was fitted on
(pose layout, window, data options, training clips; see priors.bundle.Prior), so the file
describes itself. save_prior writes it; io.load_prior reads it back.

Imports nothing from the rest of motionprior.priors, so the base class can save itself
without a cycle (base -> fileformat; io -> fileformat, registry -> families -> base)."""

from __future__ import annotations

import os
from typing import Any

import torch

FORMAT = "motionprior.prior/1"


def save_prior(prior: Any, path: str | os.PathLike, meta: dict | None = None) -> None:
    """Write a fitted MixturePrior to `path`; load_prior(path) reproduces its log_prob bit for
    bit. meta: plain values (str, numbers, lists, dicts) stored beside it."""
    prior._require_fitted()
    extra = {"meta": meta} if meta is not None else {}
    torch.save(
        {
            **extra,
            "format": FORMAT,
            "name": prior.name,
            "config": prior.config(),
            "buffers": {k: v.detach().cpu() for k, v in prior._buffers.items() if v is not None},
            "history": [float(v) for v in prior.history],
            "converged": bool(prior.converged_),
            "n_iter": int(prior.n_iter_),
            "train_loglik": prior.train_loglik_,
        },
        os.fspath(path),
    )


def read_prior_file(path: str | os.PathLike, map_location: str | torch.device) -> dict:
    """The dict save_prior wrote (weights_only: tensors and plain values only); ValueError
    naming the file if it is not one."""
    obj = torch.load(os.fspath(path), map_location=map_location, weights_only=True)
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise ValueError(f"{os.fspath(path)} is not a motionprior prior file (format {FORMAT})")
    return obj
