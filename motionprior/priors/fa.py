"""`fa`: mixture of factor analyzers, Sigma_k = Psi_k + L_k L_k^T with Psi_k diagonal.

EM of Ghahramani & Hinton (1996): E[z|x], E[zz^T|x] from the Woodbury quantities, joint update
of [L_k mu_k], then Psi_k = diag(sum r x x^T - [L mu] sum r E[z~] x^T) / N_k, floored at reg_covar
(the exact constrained maximiser, so the likelihood never decreases). O(N K D d) per iteration.
"""

from __future__ import annotations

import torch

from motionprior.priors.base import Stats
from motionprior.priors.kmeans import ClusterMoments
from motionprior.priors.lowrank import LatentFactorMixture


class FactorAnalyzerPrior(LatentFactorMixture):
    """Buffers loadings_ (K, D, d) and noise_ (K, D) (the diagonal of Psi_k);
    `from_params(weights, means, loadings, noise)`."""

    name = "fa"
    iso_noise = False

    def _noise_update(self, s: Stats, resid: torch.Tensor, nk: torch.Tensor) -> torch.Tensor:
        return (s["s2"].T - resid) / nk[:, None]

    def _init_from_moments(self, m: ClusterMoments) -> None:
        lam, sigma2 = self._init_loadings(m)
        # start every component at its cluster's PPCA solution (Psi = s^2 I), a valid FA model
        self._set(loadings_=lam, noise_=sigma2[:, None].expand(-1, lam.shape[1]))

    def n_parameters(self) -> int:
        k, d_x = self.means_.shape
        return (k - 1) + k * d_x + k * (self._loading_parameters() + d_x)

    def _marginal_buffers(self, idx: torch.Tensor) -> dict[str, torch.Tensor]:
        return {"loadings_": self.loadings_[:, idx], "noise_": self.noise_[:, idx]}
