"""`ksubspaces`: Sigma_k = sigma^2 I + rho^2 U_k U_k^T, U_k orthonormal (D x d), sigma and rho
shared, pi_k = 1/K (paper eq. 7, read as L^T L = rho^2 I).

Fit by k-subspaces (Kambhatla & Leen 1993), the sigma -> 0 limit of EM on this family:
  1. assign every point to the subspace (mu_k + span U_k) that reconstructs it best;
  2. per subspace, mu_k and U_k = mean and top-d eigenvectors of its points' scatter (PCA).
Step 1 minimises the residual over assignments and step 2 over (mu_k, U_k), so the objective
`history` records -- the mean squared residual per point -- never increases. Afterwards sigma^2
(residual variance per dimension outside the subspaces) and rho^2 (in-subspace variance minus
sigma^2) are set by maximum likelihood given the final assignment, so log_prob is the density
of the resulting uniform-weight mixture.
"""

from __future__ import annotations

from typing import Any

import torch

from motionprior.priors.base import F64, Cache, Stats
from motionprior.priors.em import _Worst
from motionprior.priors.inputs import chunks
from motionprior.priors.kmeans import ClusterMoments
from motionprior.priors.lowrank import LowRankMixture


class KSubspacesPrior(LowRankMixture):
    """Buffers basis_ (K, D, d) (orthonormal columns after fit; a marginal's rows need not be),
    sigma2_ () and rho2_ ()."""

    name = "ksubspaces"
    maximize = False
    iso_noise = True
    param_names = ("basis_", "sigma2_", "rho2_")

    @property
    def basis(self) -> torch.Tensor:
        return self.basis_

    @property
    def sigma2(self) -> float:
        return float(self.sigma2_)

    @property
    def rho2(self) -> float:
        return float(self.rho2_)

    @classmethod
    def from_params(
        cls, means: torch.Tensor, basis: torch.Tensor, sigma2: float, rho2: float, **config: Any
    ) -> KSubspacesPrior:
        """A fitted-looking prior from means (K, D), bases (K, D, d) and the two variances."""
        k = means.shape[0]
        p = cls(n_components=k, latent_dim=int(basis.shape[-1]), **config)
        p._set(
            weights_=torch.full((k,), 1.0 / k, dtype=F64, device=means.device),
            means_=means,
            shift_=torch.zeros_like(means[0]),
            basis_=basis,
            sigma2_=torch.as_tensor(sigma2, dtype=F64),
            rho2_=torch.as_tensor(rho2, dtype=F64),
        )
        return p

    def _lowrank(self) -> tuple[torch.Tensor, torch.Tensor]:
        k = self.n_components
        return self.basis_ * self.rho2_.sqrt(), self.sigma2_.expand(k)

    # ------------------------------------------------------------------ hard-assignment pass
    def _subspace_cache(self) -> Cache:
        k, d = self.n_components, self.latent_dim
        mt = self.means_ - self.shift_
        u = self.basis_
        return {
            "centre": mt,
            "proj": torch.cat([mt.T, u.permute(1, 0, 2).reshape(-1, k * d)], 1),
            "u_mu": torch.einsum("kd,kdj->kj", mt, u),
            "mm": (mt * mt).sum(1),
        }

    def _residuals(self, x: torch.Tensor, c: Cache) -> tuple[torch.Tensor, torch.Tensor]:
        """Squared reconstruction residual |r - U_k U_k^T r|^2 and in-subspace energy
        |U_k^T r|^2, r = x - mu_k, both (n, K), for centred rows x (n, D): one GEMM."""
        k, d = self.n_components, self.latent_dim
        y = x @ c["proj"]
        coords = y[:, k:].view(-1, k, d) - c["u_mu"]  # U_k^T (x - mu_k)
        inner = (coords * coords).sum(2)
        dist2 = (x * x).sum(1, keepdim=True) - 2.0 * y[:, :k] + c["mm"]
        return (dist2 - inner).clamp_min(0.0), inner

    # ------------------------------------------------------------------ hard-assignment pass
    def _pass(
        self, X: torch.Tensor, chunk: int, dtype: torch.dtype = F64
    ) -> tuple[float, Stats, _Worst, float]:
        # hard assignments in float64 whatever `dtype` (they are cheap; no rounding error to report)
        k = self.n_components
        n, d_x = X.shape
        c = self._subspace_cache()
        mt = c["centre"]
        z = {"dtype": F64, "device": X.device}
        s = {
            "counts": torch.zeros(k, **z),
            "s1": torch.zeros(k, d_x, **z),
            "scatter": torch.zeros(k, d_x, d_x, **z),
            "centre": mt,
            "resid": torch.zeros((), **z),
            "inner": torch.zeros((), **z),
        }
        worst = _Worst(k)
        for sl in chunks(n, chunk):
            x = X[sl].to(F64) - self.shift_
            resid, inner = self._residuals(x, c)
            r, a = resid.min(1)  # step 1: the best-reconstructing subspace
            s["resid"] += r.sum()
            s["inner"] += inner.gather(1, a[:, None]).sum()
            s["counts"] += torch.bincount(a, minlength=k).to(F64)
            s["s1"].index_add_(0, a, x)
            for j in torch.unique(a).tolist():
                xc = x[a == j] - mt[j]  # about the current mean: no cancellation
                s["scatter"][j] += xc.T @ xc
            worst.update(r, sl.start)
        return float(s["resid"]) / n, s, worst, 0.0

    def _m_step(self, s: Stats, c: Cache, active: torch.Tensor) -> None:
        d = self.latent_dim
        nk = s["counts"].clamp_min(1.0)
        mt = s["s1"] / nk[:, None]
        delta = mt - s["centre"]
        cov = s["scatter"] / nk[:, None, None] - delta[:, :, None] * delta[:, None, :]
        _, vec = torch.linalg.eigh(0.5 * (cov + cov.transpose(1, 2)))
        basis = vec.flip(-1)[:, :, :d].contiguous()
        keep = s["counts"] < 1.0  # empty subspace: keep it (it is re-seeded next)
        mean = mt + self.shift_
        mean[keep], basis[keep] = self.means_[keep], self.basis_[keep]
        self._set(means_=mean, basis_=basis)

    def _update(self, stats: Stats, worst: _Worst, X: torch.Tensor) -> bool:
        self._m_step(stats, {}, stats["counts"] >= 1.0)
        empty = (stats["counts"] < 1.0).nonzero().flatten().tolist()
        if not empty:
            return False
        return self._reseed(empty, stats["counts"], worst, X)

    def _update_weights(self, counts: torch.Tensor, n: int) -> None:
        k = self.n_components
        self._set(weights_=torch.full((k,), 1.0 / k, dtype=F64, device=counts.device))

    def _finish(self, s: Stats, n: int) -> None:
        d_x, d = self.n_features, self.latent_dim
        sigma2 = (s["resid"] / (n * (d_x - d))).clamp_min(self.reg_covar)
        rho2 = (s["inner"] / (n * d) - sigma2).clamp_min(self.reg_covar)
        self._set(sigma2_=sigma2, rho2_=rho2)

    # ------------------------------------------------------------------ init / misc
    def _init_from_moments(self, m: ClusterMoments) -> None:
        u, top, sigma2 = self._pca_moments(m)
        w = m.counts / m.counts.sum()
        s2 = (w * sigma2).sum()  # provisional until _finish
        r2 = ((w[:, None] * top).sum() / self.latent_dim - s2).clamp_min(self.reg_covar)
        self._set(basis_=u, sigma2_=s2, rho2_=r2)

    def _reseed(self, bad: list[int], counts: torch.Tensor, worst: _Worst, X: torch.Tensor) -> bool:
        done = super()._reseed(bad, counts, worst, X)
        self._update_weights(counts, X.shape[0])  # the base gave the new one a point's weight
        return done

    def n_parameters(self) -> int:
        k, d_x = self.means_.shape
        d = self.latent_dim
        return k * d_x + k * d * (d_x - d) + 2  # means, K points on the Grassmannian, sigma, rho

    def _marginal_buffers(self, idx: torch.Tensor) -> dict[str, torch.Tensor]:
        return {"basis_": self.basis_[:, idx], "sigma2_": self.sigma2_, "rho2_": self.rho2_}
