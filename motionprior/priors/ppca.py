"""`ppca`: mixture of probabilistic PCA, Sigma_k = sigma_k^2 I + L_k L_k^T (Tipping & Bishop 1999).

Fit by EM in the latent-variable form (component label and z missing), i.e. the mixture-of-
factor-analyzers update with Psi_k constrained to sigma_k^2 I:
sigma_k^2 = tr(sum r x x^T - [L mu] sum r E[z~] x^T) / (D N_k). Every step is O(N K D d); the
closed form (top-d eigenvectors of each weighted scatter) would need the D x D scatter of every
component, O(N K D^2) per iteration, so it is used only to initialise from the k-means clusters.
"""

from __future__ import annotations

from typing import Any

import torch

from motionprior.priors.base import Cache, Stats
from motionprior.priors.kmeans import ClusterMoments
from motionprior.priors.lowrank import LowRankMixture


class PPCAPrior(LowRankMixture):
    """Buffers loadings_ (K, D, d) and noise_ (K,) (sigma_k^2)."""

    name = "ppca"
    iso_noise = True
    param_names = ("loadings_", "noise_")

    @property
    def loadings(self) -> torch.Tensor:
        return self.loadings_

    @property
    def noise(self) -> torch.Tensor:
        """(K,) sigma_k^2."""
        return self.noise_

    @classmethod
    def from_params(
        cls,
        weights: torch.Tensor,
        means: torch.Tensor,
        loadings: torch.Tensor,
        noise: torch.Tensor,
        **config: Any,
    ) -> PPCAPrior:
        """A fitted-looking prior from (K,), (K, D), (K, D, d), (K,)."""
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
        d_x = mt.shape[1]
        sigma2 = ((s["s2"] - resid.sum(1)) / (d_x * nk)).clamp_min(self.reg_covar)
        keep = ~active
        mean = mt + self.shift_
        mean[keep], lam[keep], sigma2[keep] = (
            self.means_[keep],
            self.loadings_[keep],
            self.noise_[keep],
        )
        self._set(means_=mean, loadings_=lam, noise_=sigma2)

    def _init_from_moments(self, m: ClusterMoments) -> None:
        lam, sigma2 = self._init_loadings(m)
        self._set(loadings_=lam, noise_=sigma2)

    def _copy_component(self, src: int, dst: int) -> None:
        lam, s2 = self.loadings_.clone(), self.noise_.clone()
        lam[dst], s2[dst] = lam[src], s2[src]
        self._set(loadings_=lam, noise_=s2)

    def n_parameters(self) -> int:
        k, d_x = self.means_.shape
        return (k - 1) + k * d_x + k * (self._loading_parameters() + 1)

    def _marginal_buffers(self, idx: torch.Tensor) -> dict[str, torch.Tensor]:
        return {"loadings_": self.loadings_[:, idx], "noise_": self.noise_}
