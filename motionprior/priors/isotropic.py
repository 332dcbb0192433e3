"""`isotropic`: Sigma_k = sigma_k^2 I (spherical; k-means in the sigma -> 0 limit)."""

from __future__ import annotations

from typing import Any

import torch

from motionprior.priors.base import F64, LOG_2PI, Cache, MixturePrior, Stats
from motionprior.priors.em import scatter_spread
from motionprior.priors.kmeans import ClusterMoments


class IsotropicPrior(MixturePrior):
    """Gaussian mixture with spherical covariances; buffer variances_ (K,) holds sigma_k^2."""

    name = "isotropic"
    init_scatter = False
    param_names = ("variances_",)

    @property
    def variances(self) -> torch.Tensor:
        """(K,) sigma_k^2."""
        return self.variances_

    def _precompute(self) -> Cache:
        mt = self.means_ - self.shift_
        d = mt.shape[1]
        return {
            "means_t": mt.T.contiguous(),  # (D, K)
            "mm": (mt * mt).sum(1),
            "prec": 1.0 / self.variances_,
            "logdet": d * self.variances_.log() + d * LOG_2PI,
            "log_weights": self.weights_.log(),
        }

    def _component_log_prob(self, x: torch.Tensor, c: Cache) -> tuple[torch.Tensor, Any]:
        xx = (x * x).sum(1, keepdim=True)
        d2 = (xx - 2.0 * (x @ c["means_t"]) + c["mm"]).clamp_min(0.0)
        return -0.5 * (d2 * c["prec"] + c["logdet"]), xx

    def _new_stats(self, n_features: int, device: torch.device) -> Stats:
        k = self.n_components
        z = {"dtype": F64, "device": device}
        return {
            "counts": torch.zeros(k, **z),
            "s1": torch.zeros(n_features, k, **z),
            "s2": torch.zeros(k, **z),
        }

    def _accumulate(
        self, s: Stats, x: torch.Tensor, resp: torch.Tensor, extra: Any, c: Cache
    ) -> None:
        s["counts"] += resp.sum(0)
        s["s1"] += x.T @ resp
        s["s2"] += (extra * resp).sum(0)

    def _m_step(self, s: Stats, c: Cache, active: torch.Tensor) -> None:
        nk = s["counts"].clamp_min(1e-300)
        mt = s["s1"].T / nk[:, None]
        d = mt.shape[1]
        var = ((s["s2"] / nk - (mt * mt).sum(1)) / d).clamp_min(self.reg_covar)
        self._set_components(active, means_=mt + self.shift_, variances_=var)

    def _init_from_moments(self, m: ClusterMoments) -> None:
        self._set(variances_=m.vars.mean(1).clamp_min(self.reg_covar))

    def _raw_spread(self, s: Stats, c: Cache) -> torch.Tensor:
        return scatter_spread(s["counts"], s["s1"].T, s["s2"])

    def covariance_matrices(self) -> torch.Tensor:
        self._require_fitted()
        eye = torch.eye(self.n_features, dtype=F64, device=self.weights_.device)
        return self.variances_[:, None, None] * eye

    def n_parameters(self) -> int:
        k, d = self.means_.shape
        return (k - 1) + k * d + k

    def _sample_given(self, labels: torch.Tensor, gen: torch.Generator | None) -> torch.Tensor:
        lab = labels.to(self.weights_.device)
        eps = self._randn((labels.numel(), self.n_features), gen)
        return self.means_[lab] + eps * self.variances_[lab, None].sqrt()

    def _marginal_buffers(self, idx: torch.Tensor) -> dict[str, torch.Tensor]:
        return {"variances_": self.variances_}
