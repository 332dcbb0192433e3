"""Shared machinery of the low-rank families (fa, ppca, ksubspaces): Sigma_k = Psi_k + L_k L_k^T.

Log-densities in O(K D d) per point through the determinant lemma and the Woodbury identity
(paper eq. 2-5): with M_k = I + L^T Psi^-1 L = C C^T (d x d) and G_k = Psi^-1 L C^-T (D x d),

    log|Sigma_k|        = sum log Psi_k + 2 sum log diag C
    r^T Sigma_k^-1 r    = r^T Psi^-1 r - |G_k^T r|^2,       r = x - mu_k.

Both terms are expanded in x so that a chunk needs two GEMMs against (D, K(d+1)) and (D, K)
matrices and never an (n, K, D) difference. torch.distributions.LowRankMultivariateNormal
computes the same Woodbury form but broadcasts `x - loc` to (n, K, D) and then solves per
component, so it is neither memory-bounded nor faster; it is not used here.

The latent posterior used by the EM statistics comes out of the same GEMM:
E[z | x, k] = M^-1 L^T Psi^-1 r = C^-T G_k^T r, and Cov[z | x, k] = M^-1.
"""

from __future__ import annotations

from typing import Any, ClassVar

import torch

from motionprior.priors.base import F64, LOG_2PI, Cache, MixturePrior, Stats
from motionprior.priors.em import scatter_spread
from motionprior.priors.kmeans import ClusterMoments


class LowRankMixture(MixturePrior):
    """Base of fa/ppca/ksubspaces. Subclasses provide `_lowrank()` -> (loadings (K, D, d),
    noise (K, D) or, when `iso_noise`, (K,))."""

    iso_noise: ClassVar[bool] = False
    init_scatter = True

    def __init__(self, n_components: int = 50, latent_dim: int = 5, **kwargs: Any) -> None:
        super().__init__(n_components, **kwargs)
        if not (isinstance(latent_dim, int) and latent_dim >= 1):
            raise ValueError(f"latent_dim must be a positive int, got {latent_dim!r}")
        self.latent_dim = latent_dim

    def config(self) -> dict[str, Any]:
        return {**super().config(), "latent_dim": self.latent_dim}

    def _check_dims(self, n_features: int) -> None:
        if self.latent_dim >= n_features:
            raise ValueError(f"latent_dim={self.latent_dim} must be smaller than D={n_features}")

    def _lowrank(self) -> tuple[torch.Tensor, torch.Tensor]:
        raise NotImplementedError

    @classmethod
    def _config_from_params(cls, buffers: dict[str, torch.Tensor]) -> dict[str, Any]:
        return {"latent_dim": int(buffers[cls.param_names[0]].shape[-1])}

    # ------------------------------------------------------------------ density
    def _precompute(self) -> Cache:
        lam, noise = self._lowrank()
        k, d_x, d = lam.shape
        mt = self.means_ - self.shift_
        pinv = 1.0 / noise
        pl = lam * (pinv[:, None, None] if self.iso_noise else pinv[:, :, None])  # Psi^-1 L
        eye = torch.eye(d, dtype=F64, device=lam.device).expand(k, d, d)
        chol = torch.linalg.cholesky(eye + lam.transpose(1, 2) @ pl)
        c_inv = torch.linalg.solve_triangular(chol, eye, upper=False)
        g = pl @ c_inv.transpose(1, 2)  # (K, D, d)
        logdet_noise = d_x * noise.log() if self.iso_noise else noise.log().sum(1)
        logdet = logdet_noise + 2.0 * torch.diagonal(chol, dim1=-2, dim2=-1).log().sum(-1)
        out = {
            "c_inv": c_inv,
            "m_inv": c_inv.transpose(1, 2) @ c_inv,
            "log_weights": self.weights_.log(),
        }
        const = logdet + d_x * LOG_2PI
        if self.iso_noise:  # r^T r / s^2 = (x.x - 2 x.mu + mu.mu) / s^2
            lin = (-2.0 * mt * pinv[:, None]).T
            out["pinv"] = pinv
            const = const + (mt * mt).sum(1) * pinv
        else:  # sum_j (x_j^2 - 2 x_j mu_j + mu_j^2) / psi_j
            lin = (-2.0 * mt * pinv).T
            out["prec_t"] = pinv.T.contiguous()
            const = const + (mt * mt * pinv).sum(1)
        # latent columns ordered (K, d): each component's (n, d) block is a row-major matrix
        # with a leading dimension, which bmm reads in place for E[z] (no transposing copy)
        g_kd = g.permute(1, 0, 2).reshape(d_x, k * d)
        g_mu = torch.einsum("kd,kdj->kj", mt, g).reshape(k * d)
        out["proj"] = torch.cat([lin, g_kd], 1).contiguous()
        out["bias"] = torch.cat([const, -g_mu])
        return out

    def _component_log_prob(self, x: torch.Tensor, c: Cache) -> tuple[torch.Tensor, Any]:
        n, k, d = x.shape[0], self.n_components, self.latent_dim
        # one GEMM for the linear terms (+ constants) and the whitened latent coordinates
        y = torch.addmm(c["bias"], x, c["proj"])
        pc = y[:, k:].view(n, k, d)  # pc[:, k, j] = (G_k^T (x - mu_k))_j
        if self.iso_noise:
            sq = (x * x).sum(1, keepdim=True)
            maha = torch.addcmul(y[:, :k], sq, c["pinv"])
        else:
            sq = x * x
            maha = torch.addmm(y[:, :k], sq, c["prec_t"])
        maha = maha - (pc * pc).sum(2)  # minus the Woodbury correction |G_k^T r|^2
        return -0.5 * maha, (pc, sq)

    # ------------------------------------------------------------------ EM statistics
    def _new_stats(self, n_features: int, device: torch.device) -> Stats:
        k, d = self.n_components, self.latent_dim
        z = {"dtype": F64, "device": device}
        return {
            "counts": torch.zeros(k, **z),
            "sx": torch.zeros(n_features, k * (d + 1), **z),  # [sum r x | sum r x E[z]^T]
            "sz": torch.zeros(k, d, **z),
            "szz": torch.zeros(k, d, d, **z),
            "s2": torch.zeros(k, **z) if self.iso_noise else torch.zeros(n_features, k, **z),
        }

    def _accumulate(
        self, s: Stats, x: torch.Tensor, resp: torch.Tensor, extra: Any, c: Cache
    ) -> None:
        pc, sq = extra
        n, k, d = pc.shape
        # posterior means E[z | x, k] = C_k^-T pc: one bmm over K, reading pc in place
        ez = torch.bmm(pc.transpose(0, 1), c["c_inv"])  # (K, n, d)
        rez = ez * resp.T[:, :, None]
        w = torch.empty(n, k * (d + 1), dtype=x.dtype, device=x.device)
        w[:, :k] = resp
        w[:, k:].view(n, k, d).copy_(rez.transpose(0, 1))
        s["counts"] += resp.sum(0)
        s["sx"] += x.T @ w  # one GEMM for the means and the cross moments of all components
        s["sz"] += rez.sum(1)
        s["szz"] += torch.bmm(rez.transpose(1, 2), ez)
        s["s2"] += (sq * resp).sum(0) if self.iso_noise else sq.T @ resp

    def _solve_loadings(self, s: Stats, c: Cache, active: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Ghahramani & Hinton (1996) joint update of [L_k mu_k]: returns (loadings (K, D, d),
        centred means (K, D), residual sum (K, D) = diag(sum r x x^T) - diag([L mu] sum r z~ x^T))
        with z~ = [z; 1]; a noise update then divides the residual by the counts."""
        k, d = self.n_components, self.latent_dim
        nk = s["counts"]
        d_x = s["sx"].shape[0]
        s1 = s["sx"][:, :k].T
        sxz = s["sx"][:, k:].view(d_x, k, d).permute(1, 0, 2)  # (K, D, d)
        sz = s["sz"]
        a = torch.zeros(k, d + 1, d + 1, dtype=F64, device=nk.device)
        a[:, :d, :d] = nk[:, None, None] * c["m_inv"] + s["szz"]
        a[:, :d, d] = sz
        a[:, d, :d] = sz
        a[:, d, d] = nk
        a[~active] = torch.eye(d + 1, dtype=F64, device=nk.device)
        b = torch.cat([sxz, s1[:, :, None]], 2)  # (K, D, d+1) = sum r x E[z~]^T
        lt = torch.linalg.solve(a, b.transpose(1, 2)).transpose(1, 2)
        return lt[:, :, :d], lt[:, :, d], (b * lt).sum(2)

    # ------------------------------------------------------------------ init / misc
    def _pca_moments(self, m: ClusterMoments) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Tipping & Bishop closed form per hard cluster: (U (K, D, d), top eigenvalues (K, d),
        sigma^2 (K,) = mean of the discarded eigenvalues)."""
        d = self.latent_dim
        lam, vec = torch.linalg.eigh(0.5 * (m.covs + m.covs.transpose(1, 2)))
        lam = lam.flip(-1).clamp_min(0.0)
        vec = vec.flip(-1)
        sigma2 = lam[:, d:].mean(1).clamp_min(self.reg_covar)
        return vec[:, :, :d].contiguous(), lam[:, :d], sigma2

    def _init_loadings(self, m: ClusterMoments) -> tuple[torch.Tensor, torch.Tensor]:
        """PPCA solution of each hard cluster: loadings U (V - s^2)^1/2 and s^2. Columns are kept
        off zero (a zero column is a fixed point of EM)."""
        u, top, sigma2 = self._pca_moments(m)
        scale = (top - sigma2[:, None]).clamp_min(1e-3 * sigma2[:, None]).sqrt()
        return u * scale[:, None, :], sigma2

    def covariance_matrices(self) -> torch.Tensor:
        self._require_fitted()
        lam, noise = self._lowrank()
        noise = noise[:, None].expand(-1, lam.shape[1]) if self.iso_noise else noise
        return torch.diag_embed(noise) + lam @ lam.transpose(1, 2)

    def _sample_given(self, labels: torch.Tensor, gen: torch.Generator | None) -> torch.Tensor:
        lab = labels.to(self.weights_.device)
        lam, noise = self._lowrank()
        n, d_x = labels.numel(), self.n_features
        z = self._randn((n, self.latent_dim), gen)
        out = self._randn((n, d_x), gen)
        sd = noise.sqrt()
        for k in torch.unique(lab).tolist():  # x = mu + L z + Psi^1/2 eps, per component
            rows = lab == k
            out[rows] = self.means_[k] + z[rows] @ lam[k].T + out[rows] * sd[k]
        return out

    def _loading_parameters(self) -> int:
        """Free parameters of one D x d loading matrix modulo rotations of the latent space."""
        d_x, d = self.n_features, self.latent_dim
        return d_x * d - d * (d - 1) // 2


class LatentFactorMixture(LowRankMixture):
    """Base of fa and ppca: buffers loadings_ (K, D, d) and noise_ (the diagonal of Psi_k,
    (K, D) for fa or (K,) sigma_k^2 for ppca), one EM that differs only in the noise update."""

    param_names = ("loadings_", "noise_")

    @property
    def loadings(self) -> torch.Tensor:
        """(K, D, d) factor loadings L_k."""
        return self.loadings_

    @property
    def noise(self) -> torch.Tensor:
        """(K, D) diagonal of Psi_k (fa) or (K,) sigma_k^2 (ppca)."""
        return self.noise_

    def _lowrank(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.loadings_, self.noise_

    def _noise_update(self, s: Stats, resid: torch.Tensor, nk: torch.Tensor) -> torch.Tensor:
        """The constrained maximiser of Psi_k given the residual sums (K, D) and counts (K,)."""
        raise NotImplementedError

    def _raw_spread(self, s: Stats, c: Cache) -> torch.Tensor:
        k = self.n_components
        sq = s["s2"] if self.iso_noise else s["s2"].sum(0)
        return scatter_spread(s["counts"], s["sx"][:, :k].T, sq)

    def _m_step(self, s: Stats, c: Cache, active: torch.Tensor) -> None:
        lam, mt, resid = self._solve_loadings(s, c, active)
        noise = self._noise_update(s, resid, s["counts"].clamp_min(1e-300))
        self._set_components(
            active, means_=mt + self.shift_, loadings_=lam, noise_=noise.clamp_min(self.reg_covar)
        )
