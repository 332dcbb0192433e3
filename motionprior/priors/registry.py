"""Names -> classes, and build_prior(name, **options) with strict option checking."""

from __future__ import annotations

import inspect
from typing import Any

from motionprior.priors.base import MixturePrior
from motionprior.priors.diag import DiagonalPrior
from motionprior.priors.fa import FactorAnalyzerPrior
from motionprior.priors.full import FullPrior
from motionprior.priors.isotropic import IsotropicPrior
from motionprior.priors.ksubspaces import KSubspacesPrior
from motionprior.priors.ppca import PPCAPrior

REGISTRY: dict[str, type[MixturePrior]] = {
    cls.name: cls
    for cls in (
        FactorAnalyzerPrior,
        PPCAPrior,
        KSubspacesPrior,
        IsotropicPrior,
        DiagonalPrior,
        FullPrior,
    )
}
PRIORS: tuple[str, ...] = ("fa", "ppca", "ksubspaces", "isotropic", "diag", "full")


def _options(cls: type[MixturePrior]) -> set[str]:
    names: set[str] = set()
    for klass in cls.__mro__:
        if "__init__" in vars(klass):
            params = inspect.signature(klass.__init__).parameters.values()
            names |= {p.name for p in params if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)}
    return names - {"self"}


def build_prior(name: str, **options: Any) -> MixturePrior:
    """A new, unfitted prior: build_prior("fa", n_components=50, latent_dim=5, ...), or
    build_prior(**cfg.prior) with the Hydra group conf/prior (name is a keyword there).

    Accepts every constructor option of the family; `latent_dim` is accepted and ignored by the
    families without a latent space (isotropic, diag, full). Unknown options raise TypeError,
    so a misspelt Hydra override (`prior.n_component=5`) fails instead of being dropped.
    """
    if name not in REGISTRY:
        raise ValueError(f"unknown prior {name!r}; choose one of {', '.join(PRIORS)}")
    cls = REGISTRY[name]
    valid = _options(cls)
    if "latent_dim" not in valid:
        options.pop("latent_dim", None)
    unknown = sorted(set(options) - valid)
    if unknown:
        raise TypeError(
            f"unknown option(s) for prior {name!r}: {', '.join(unknown)} "
            f"(valid: {', '.join(sorted(valid | {'latent_dim'}))})"
        )
    return cls(**options)
