"""Optimisers for batches of independent problems."""

from motionprior.optim.lbfgs import LBFGSResult, batched_lbfgs, lbfgs_each, lbfgs_summed

__all__ = ["LBFGSResult", "batched_lbfgs", "lbfgs_each", "lbfgs_summed"]
