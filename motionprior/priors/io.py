"""save_prior / load_prior: one torch.save file holding the family name, its config, the float64
buffers and the fit history; loaded with weights_only=True (no pickled code)."""

from __future__ import annotations

import os

import torch

from motionprior.priors.base import MixturePrior
from motionprior.priors.registry import build_prior

FORMAT = "motionprior.prior/1"


def save_prior(prior: MixturePrior, path: str | os.PathLike) -> None:
    """Write `prior` to `path`; load_prior(path) reproduces its log_prob bit for bit."""
    prior._require_fitted()
    torch.save(
        {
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


def load_prior(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> MixturePrior:
    """Read a file written by MixturePrior.save / save_prior; buffers land on `map_location`."""
    obj = torch.load(os.fspath(path), map_location=map_location, weights_only=True)
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise ValueError(f"{os.fspath(path)} is not a motionprior prior file (format {FORMAT})")
    prior = build_prior(obj["name"], **obj["config"])
    prior._set(**obj["buffers"])
    prior.history = list(obj["history"])
    prior.converged_ = obj["converged"]
    prior.n_iter_ = obj["n_iter"]
    prior.train_loglik_ = obj.get("train_loglik")
    return prior
