"""`fa`: mixture of factor analyzers, Sigma_k = Psi_k + L_k L_k^T with Psi_k diagonal.

EM of Ghahramani & Hinton (1996): E[z|x], E[zz^T|x] from the Woodbury quantities, joint update
of [L_k mu_k], then Psi_k = diag(sum r x x^T - [L mu] sum r E[z~] x^T) / N_k, floored at reg_covar
(the exact constrained maximiser, so the likelihood never decreases). O(N K D d) per iteration.
"""

from __future__ import annotations

from typing import Any

import torch

from motionprior.priors.base import Cache, Stats
from motionprior.priors.kmeans import ClusterMoments
from motionprior.priors.lowrank import LowRankMixture


class FactorAnalyzerPrior(LowRankMixture):
    """Buffers loadings_ (K, D, d) and noise_ (K, D) (the diagonal of Psi_k)."""

    name = "fa"
    iso_noise = False
    param_names = ("loadings_", "noise_")

    @property
    def loadings(self) -> torch.Tensor:
        return self.loadings_

    @property
    def noise(self) -> torch.Tensor:
        """(K, D) diagonal of Psi_k."""
        return self.noise_

    @classmethod
    def from_params(
        cls,
        weights: torch.Tensor,
        means: torch.Tensor,
        loadings: torch.Tensor,
        noise: torch.Tensor,
        **config: Any,
    ) -> FactorAnalyzerPrior:
        """A fitted-looking prior from (K,), (K, D), (K, D, d), (K, D)."""
        p = cls(n_components=int(weights.numel()), latent_dim=int(loadings.shape[-1]), **config)
        p._set(
            weights_=weights,
            means_=means,
            shift_=torch.zeros_like(means[0]),
            loadings_=loadings,
            noise_=noise,
        )
        return p

    def _lowrank(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.loadings_, self.noise_

    def _m_step(self, s: Stats, c: Cache, active: torch.Tensor) -> None:
        lam, mt, resid = self._solve_loadings(s, c, active)
        nk = s["counts"].clamp_min(1e-300)
        psi = ((s["s2"].T - resid) / nk[:, None]).clamp_min(self.reg_covar)
        keep = ~active
        mean = mt + self.shift_
        mean[keep], lam[keep], psi[keep] = (
            self.means_[keep],
            self.loadings_[keep],
            self.noise_[keep],
        )
        self._set(means_=mean, loadings_=lam, noise_=psi)

    def _init_from_moments(self, m: ClusterMoments) -> None:
        lam, sigma2 = self._init_loadings(m)
        # start every component at its cluster's PPCA solution (Psi = s^2 I), a valid FA model
        self._set(loadings_=lam, noise_=sigma2[:, None].expand(-1, lam.shape[1]))

    def _copy_component(self, src: int, dst: int) -> None:
        lam, psi = self.loadings_.clone(), self.noise_.clone()
        lam[dst], psi[dst] = lam[src], psi[src]
        self._set(loadings_=lam, noise_=psi)

    def n_parameters(self) -> int:
        k, d_x = self.means_.shape
        return (k - 1) + k * d_x + k * (self._loading_parameters() + d_x)

    def _marginal_buffers(self, idx: torch.Tensor) -> dict[str, torch.Tensor]:
        return {"loadings_": self.loadings_[:, idx], "noise_": self.noise_[:, idx]}
