"""`ppca`: mixture of probabilistic PCA, Sigma_k = sigma_k^2 I + L_k L_k^T (Tipping & Bishop 1999).

Fit by EM in the latent-variable form (component label and z missing), i.e. the mixture-of-
factor-analyzers update with Psi_k constrained to sigma_k^2 I:
sigma_k^2 = tr(sum r x x^T - [L mu] sum r E[z~] x^T) / (D N_k). Every step is O(N K D d); the
closed form (top-d eigenvectors of each weighted scatter) would need the D x D scatter of every
component, O(N K D^2) per iteration, so it is used only to initialise from the k-means clusters.
"""

from __future__ import annotations

import torch

from motionprior.priors.base import Stats
from motionprior.priors.kmeans import ClusterMoments
from motionprior.priors.lowrank import LatentFactorMixture


class PPCAPrior(LatentFactorMixture):
    """Buffers loadings_ (K, D, d) and noise_ (K,) (sigma_k^2);
    `from_params(weights, means, loadings, noise)`."""

    name = "ppca"
    iso_noise = True

    def _noise_update(self, s: Stats, resid: torch.Tensor, nk: torch.Tensor) -> torch.Tensor:
        return (s["s2"] - resid.sum(1)) / (resid.shape[1] * nk)

    def _init_from_moments(self, m: ClusterMoments) -> None:
        lam, sigma2 = self._init_loadings(m)
        self._set(loadings_=lam, noise_=sigma2)

    def n_parameters(self) -> int:
        k, d_x = self.means_.shape
        return (k - 1) + k * d_x + k * (self._loading_parameters() + 1)

    def _marginal_buffers(self, idx: torch.Tensor) -> dict[str, torch.Tensor]:
        return {"loadings_": self.loadings_[:, idx], "noise_": self.noise_}
