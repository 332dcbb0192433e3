"""save_prior / load_prior: the prior file (fileformat.py) written and read back as a prior of
its family (through the registry); loaded with weights_only=True (no pickled code)."""

from __future__ import annotations

import os

import torch

from motionprior.priors.base import MixturePrior
from motionprior.priors.fileformat import FORMAT, read_prior_file, save_prior
from motionprior.priors.registry import build_prior

__all__ = ["FORMAT", "load_prior", "save_prior"]


def load_prior(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> MixturePrior:
    """Read a file written by MixturePrior.save / save_prior; buffers land on `map_location`."""
    obj = read_prior_file(path, map_location)
    prior = build_prior(obj["name"], **obj["config"])
    prior._set(**obj["buffers"])
    prior.history = list(obj["history"])
    prior.converged_ = obj["converged"]
    prior.n_iter_ = obj["n_iter"]
    prior.train_loglik_ = obj.get("train_loglik")
    return prior
