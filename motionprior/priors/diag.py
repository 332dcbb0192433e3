"""`diag`: Sigma_k diagonal (every variable independent within a component)."""

from __future__ import annotations

from typing import Any

import torch

from motionprior.priors.base import F64, LOG_2PI, Cache, MixturePrior, Stats
from motionprior.priors.em import scatter_spread
from motionprior.priors.kmeans import ClusterMoments


class DiagonalPrior(MixturePrior):
    """Gaussian mixture with diagonal covariances; buffer variances_ (K, D)."""

    name = "diag"
    init_scatter = False
    param_names = ("variances_",)

    @property
    def variances(self) -> torch.Tensor:
        """(K, D) per-dimension variances of each component."""
        return self.variances_

    def _precompute(self) -> Cache:
        prec = 1.0 / self.variances_
        mt = self.means_ - self.shift_
        d = mt.shape[1]
        return {
            "prec_t": prec.T.contiguous(),  # (D, K)
            "lin": (-2.0 * mt * prec).T.contiguous(),  # (D, K)
            "const": (mt * mt * prec).sum(1) + self.variances_.log().sum(1) + d * LOG_2PI,
            "log_weights": self.weights_.log(),
        }

    def _component_log_prob(self, x: torch.Tensor, c: Cache) -> tuple[torch.Tensor, Any]:
        # sum_j (x_j - mu_kj)^2 / s_kj expanded into two GEMMs: no (n, K, D) difference tensor
        x2 = x * x
        return -0.5 * (x2 @ c["prec_t"] + x @ c["lin"] + c["const"]), x2

    def _new_stats(self, n_features: int, device: torch.device) -> Stats:
        k = self.n_components
        z = {"dtype": F64, "device": device}
        return {
            "counts": torch.zeros(k, **z),
            "s1": torch.zeros(n_features, k, **z),
            "s2": torch.zeros(n_features, k, **z),
        }

    def _accumulate(
        self, s: Stats, x: torch.Tensor, resp: torch.Tensor, extra: Any, c: Cache
    ) -> None:
        s["counts"] += resp.sum(0)
        s["s1"] += x.T @ resp
        s["s2"] += extra.T @ resp

    def _m_step(self, s: Stats, c: Cache, active: torch.Tensor) -> None:
        nk = s["counts"].clamp_min(1e-300)[:, None]
        mt = s["s1"].T / nk
        var = (s["s2"].T / nk - mt * mt).clamp_min(self.reg_covar)
        self._set_components(active, means_=mt + self.shift_, variances_=var)

    def _init_from_moments(self, m: ClusterMoments) -> None:
        self._set(variances_=m.vars.clamp_min(self.reg_covar))

    def _raw_spread(self, s: Stats, c: Cache) -> torch.Tensor:
        return scatter_spread(s["counts"], s["s1"].T, s["s2"].sum(0))

    def covariance_matrices(self) -> torch.Tensor:
        self._require_fitted()
        return torch.diag_embed(self.variances_)

    def n_parameters(self) -> int:
        k, d = self.means_.shape
        return (k - 1) + 2 * k * d

    def _sample_given(self, labels: torch.Tensor, gen: torch.Generator | None) -> torch.Tensor:
        lab = labels.to(self.weights_.device)
        eps = self._randn((labels.numel(), self.n_features), gen)
        return self.means_[lab] + eps * self.variances_[lab].sqrt()

    def _marginal_buffers(self, idx: torch.Tensor) -> dict[str, torch.Tensor]:
        return {"variances_": self.variances_[:, idx]}
