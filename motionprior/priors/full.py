"""`full`: unconstrained Sigma_k (the least constrained prior; O(K D^2) per point)."""

from __future__ import annotations

from typing import Any

import torch

from motionprior.priors.base import F64, LOG_2PI, Cache, MixturePrior, Stats
from motionprior.priors.kmeans import ClusterMoments


def floor_eigenvalues(cov: torch.Tensor, floor: float) -> torch.Tensor:
    """(..., D, D) symmetric matrices with eigenvalues clipped at `floor` (the maximiser of the
    Gaussian likelihood under Sigma >= floor * I, so EM stays monotone with the floor)."""
    cov = 0.5 * (cov + cov.transpose(-1, -2))
    lam, vec = torch.linalg.eigh(cov)
    if bool((lam >= floor).all()):
        return cov
    return (vec * lam.clamp_min(floor)[..., None, :]) @ vec.transpose(-1, -2)


class FullPrior(MixturePrior):
    """Gaussian mixture with full covariances; buffer covariances_ (K, D, D)."""

    name = "full"
    init_scatter = True
    param_names = ("covariances_",)

    @property
    def covariances(self) -> torch.Tensor:
        return self.covariances_

    def _precompute(self) -> Cache:
        chol = torch.linalg.cholesky(self.covariances_)
        eye = torch.eye(chol.shape[-1], dtype=F64, device=chol.device).expand_as(chol)
        # maha = |L^-1 (x - mu)|^2 = |(x - mu) L^-T|^2: rows times the upper factor L^-T
        prec_chol = torch.linalg.solve_triangular(chol, eye, upper=False).transpose(-1, -2)
        d = chol.shape[-1]
        logdet = 2.0 * torch.diagonal(chol, dim1=-2, dim2=-1).log().sum(-1)
        return {
            "means_c": self.means_ - self.shift_,
            "prec_chol": prec_chol.contiguous(),
            "const": logdet + d * LOG_2PI,
            "log_weights": self.weights_.log(),
        }

    def _component_log_prob(self, x: torch.Tensor, c: Cache) -> tuple[torch.Tensor, Any]:
        # one (n, D) x (D, D) GEMM per component on centred rows (centring per component keeps
        # float32 evaluation accurate; batching all K would need an (n, K, D) tensor)
        maha = [
            ((x - mu) @ p).square().sum(1)
            for mu, p in zip(c["means_c"], c["prec_chol"], strict=True)
        ]
        return -0.5 * (torch.stack(maha, 1) + c["const"]), None

    def _new_stats(self, n_features: int, device: torch.device) -> Stats:
        k = self.n_components
        z = {"dtype": F64, "device": device}
        return {
            "counts": torch.zeros(k, **z),
            "s1": torch.zeros(n_features, k, **z),
            "scatter": torch.zeros(k, n_features, n_features, **z),
        }

    def _accumulate(
        self, s: Stats, x: torch.Tensor, resp: torch.Tensor, extra: Any, c: Cache
    ) -> None:
        s["counts"] += resp.sum(0)
        s["s1"] += x.T @ resp
        for k, mu in enumerate(c["means_c"]):
            r = resp[:, k]
            rows = r.nonzero()[:, 0]
            if rows.numel() == 0:
                continue
            if rows.numel() < 0.5 * r.numel():  # responsibilities are mostly exact zeros: skip them
                xc, r = x[rows] - mu, r[rows]
            else:
                xc = x - mu  # scatter about the current mean, corrected in the M-step
            s["scatter"][k] += (xc * r[:, None]).T @ xc

    def _m_step(self, s: Stats, c: Cache, active: torch.Tensor) -> None:
        nk = s["counts"].clamp_min(1e-300)
        mt = s["s1"].T / nk[:, None]
        delta = mt - c["means_c"]
        cov = s["scatter"] / nk[:, None, None] - delta[:, :, None] * delta[:, None, :]
        cov = floor_eigenvalues(cov, self.reg_covar)
        self._set_components(active, means_=mt + self.shift_, covariances_=cov)

    def _init_from_moments(self, m: ClusterMoments) -> None:
        self._set(covariances_=floor_eigenvalues(m.covs, self.reg_covar))

    def _raw_spread(self, s: Stats, c: Cache) -> torch.Tensor:
        # the scatter is about the E-step's means: trace / n_k - |new mean - old mean|^2
        nk = s["counts"].clamp_min(1e-300)
        delta = s["s1"].T / nk[:, None] - c["means_c"]
        trace = torch.diagonal(s["scatter"], dim1=-2, dim2=-1).sum(1)
        return (trace / nk - (delta * delta).sum(1)) / delta.shape[1]

    def covariance_matrices(self) -> torch.Tensor:
        self._require_fitted()
        return self.covariances_

    def n_parameters(self) -> int:
        k, d = self.means_.shape
        return (k - 1) + k * d + k * d * (d + 1) // 2

    def _sample_given(self, labels: torch.Tensor, gen: torch.Generator | None) -> torch.Tensor:
        lab = labels.to(self.weights_.device)
        chol = torch.linalg.cholesky(self.covariances_)
        out = self._randn((labels.numel(), self.n_features), gen)
        for k in torch.unique(lab).tolist():  # per component: no (n, D, D) gather
            rows = lab == k
            out[rows] = self.means_[k] + out[rows] @ chol[k].T
        return out

    def _marginal_buffers(self, idx: torch.Tensor) -> dict[str, torch.Tensor]:
        return {"covariances_": self.covariances_[:, idx][:, :, idx]}
