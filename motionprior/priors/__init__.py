"""Statistical motion priors: Gaussian mixtures with constrained covariances, fit by EM.

    from motionprior.priors import build_prior, load_prior, PRIORS
    p = build_prior("fa", n_components=50, latent_dim=5).fit(X)   # X: (N, D)
    p.log_prob(X)                                                   # (N,), differentiable

Families (PRIORS): fa (Psi + L L^T), ppca (s^2 I + L L^T), ksubspaces (s^2 I + r^2 U U^T,
shared s, r, uniform weights), isotropic (s^2 I), diag, full.
"""

from motionprior.priors.base import MixturePrior
from motionprior.priors.bundle import Prior
from motionprior.priors.diag import DiagonalPrior
from motionprior.priors.fa import FactorAnalyzerPrior
from motionprior.priors.full import FullPrior
from motionprior.priors.inputs import ConvergenceWarning, PriorWarning
from motionprior.priors.io import load_prior, save_prior
from motionprior.priors.isotropic import IsotropicPrior
from motionprior.priors.ksubspaces import KSubspacesPrior
from motionprior.priors.lowrank import LowRankMixture
from motionprior.priors.ppca import PPCAPrior
from motionprior.priors.registry import PRIORS, REGISTRY, build_prior
from motionprior.priors.selection import best, format_table, select_model

__all__ = [
    "PRIORS",
    "REGISTRY",
    "build_prior",
    "load_prior",
    "save_prior",
    "select_model",
    "best",
    "format_table",
    "MixturePrior",
    "Prior",
    "LowRankMixture",
    "FactorAnalyzerPrior",
    "PPCAPrior",
    "KSubspacesPrior",
    "IsotropicPrior",
    "DiagonalPrior",
    "FullPrior",
    "PriorWarning",
    "ConvergenceWarning",
]
