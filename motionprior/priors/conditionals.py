"""Conditionals of a Gaussian mixture over pose windows: the prior of one frame given the last.

With the history h fixed, p([x, h]) = sum_k pi_k N(h | mu_kh, S_khh) N(x | mu_k(h), C_k): a
mixture of the conditionals of x given h. C_k = S_kxx - S_kxh S_khh^-1 S_khx does not depend on
h, so its whitening factor U_k (C_k^-1 = U_k^T U_k) is computed once per prior
(`ConditionalPrior`, cached); per frame only the conditional means mu_k(h) and the log-weights
b_k(h) change (`FramePrior`). Then E_prior = -logsumexp_k (b_k - |U_k (x - mu_k)|^2 / 2) exactly
(up to round-off it is -prior.log_prob([x, h])), its gradient is sum_k g_k C_k^-1 (x - mu_k)
with the responsibilities g_k = p(k | x, h), and the matrix `prior_curvature` gives is
sum_k g_k C_k^-1: the Hessian of the EM (Jensen) upper bound of E_prior at x, i.e. the exact
Hessian minus its positive semi-definite between-component scatter, so always positive
definite. `mode="dominant"` (the dominant component's residuals alone) is kept for comparison.

Pruning: b_k(h) is so peaked (1.4 components on average within 100 nats of the largest on real
walks, of K = 50) that each frame evaluates only the components near the top, with a bound
check at every evaluation that widens the selection where the dropped ones could matter: the
prior costs ~K times less and stays exact. A batch may mix priors (`frame_prior`).

Mixtures of factor analysers (fa, ppca: S_k = Psi_k + W_k W_k^T) take a cheaper exact route
(`LowRankConditional`): -log N([x, h] | mu_k, S_k) needs only the joint precision S_k^-1 =
Psi_k^-1 - A_k A_k^T (A_k = Psi_k^-1 W_k L_k^-T, L_k L_k^T = I + W_k^T Psi_k^-1 W_k), whose
x-block is the conditional precision C_k^-1. Every component then costs O((D + D_h) d) per
evaluation instead of O(D^2), so all K are evaluated (no pruning, no copies of matrices).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import torch
from torch import Tensor, nn

__all__ = [
    "ConditionalPrior",
    "FramePrior",
    "LowRankConditional",
    "LowRankFrame",
    "conditional_prior",
    "frame_prior",
    "lowrank_conditional",
    "prior_curvature",
    "prior_energy",
    "prior_terms",
]

LOG_2PI = math.log(2.0 * math.pi)
#: a frame starts with the components whose weight b_k(h) is within this many nats of the
#: largest: on real walks the poses sit 20-35 nats under it, and one or two components qualify
_PRUNE_NATS = 100.0
#: dropped components may change E_prior by at most e^-_SAFE_NATS (~1e-13) at any evaluation
_SAFE_NATS = 30.0
#: where that bound fails, the selection is widened to the components within _SAFE_NATS +
#: _MARGIN_NATS of the log-density at the new x, so E_prior may rise this much before the next
_MARGIN_NATS = 50.0
#: gather the kept components' matrices only when they are at most this fraction of K
_GATHER_FRACTION = 0.25


@dataclass
class ConditionalPrior:
    """A Gaussian mixture over [x (D), h (D_h)] as per-component conditionals of x given h.

    log p([x, h]) = logsumexp_k (log pi_k + log N(h | mu_kh, S_khh) + log N(x | mu_k(h), C_k)),
    mu_k(h) = mu_kx + A_k (h - mu_kh), A_k = S_kxh S_khh^-1, C_k = S_kxx - A_k S_khx = (U_k^T
    U_k)^-1 (U_k lower triangular), S_khh^-1 = V_k^T V_k. All that depends on h is affine in h.

    const: (K,) log pi_k - log|C_k| / 2 - log|S_khh| / 2 - (D + D_h) log(2 pi) / 2.
    hist_cat: (D_h, K D_h) the V_k^T side by side; hist_mu: (K D_h,) the V_k mu_kh, so that
    h @ hist_cat - hist_mu holds every V_k (h - mu_kh).
    gain: (K, D, D_h) the U_k A_k; gain_mu: (K, D) the U_k (mu_kx - A_k mu_kh), so that
    U_k mu_k(h) = gain_mu_k + gain_k h; gain_cat: (D_h, K D) the gain_k^T side by side.
    whiten: (K, D, D) U_k; whiten_cat: (D, K D) the U_k^T side by side; precision: (K, D, D).
    """

    const: Tensor
    hist_cat: Tensor
    hist_mu: Tensor
    gain: Tensor
    gain_mu: Tensor
    gain_cat: Tensor
    whiten: Tensor
    whiten_cat: Tensor
    precision: Tensor

    @classmethod
    def from_prior(
        cls, prior: nn.Module, dim: int, dtype: torch.dtype, device: torch.device
    ) -> ConditionalPrior:
        """Precompute from `prior.weights` (K,), `means` (K, D_w), `covariance_matrices()`
        (K, D_w, D_w); x is the first `dim` columns of the prior's windows."""
        f64 = torch.float64
        cov = prior.covariance_matrices().to(device=device, dtype=f64)
        means = prior.means.to(device=device, dtype=f64)
        log_w = prior.weights.to(device=device, dtype=f64).log()
        K, Dw = means.shape
        D, Dh = dim, Dw - dim
        sxx, sxh, shh = cov[:, :D, :D], cov[:, :D, D:], cov[:, D:, D:]
        mx, mh = means[:, :D], means[:, D:]
        if Dh:
            lh = torch.linalg.cholesky(shh)
            eye_h = torch.eye(Dh, dtype=f64, device=device).expand(K, Dh, Dh)
            vh = torch.linalg.solve_triangular(lh, eye_h, upper=False)  # V = L_h^-1
            gain = sxh @ (vh.transpose(1, 2) @ vh)
            cond = sxx - gain @ sxh.transpose(1, 2)
            logdet_h = 2.0 * torch.diagonal(lh, dim1=-2, dim2=-1).log().sum(-1)
        else:
            vh, gain = shh, sxh  # empty
            cond, logdet_h = sxx, torch.zeros_like(log_w)
        cond = 0.5 * (cond + cond.transpose(1, 2))
        lc = torch.linalg.cholesky(cond)
        eye = torch.eye(D, dtype=f64, device=device).expand(K, D, D)
        u = torch.linalg.solve_triangular(lc, eye, upper=False)  # U = L_c^-1: |U r|^2 = r C^-1 r
        logdet_c = 2.0 * torch.diagonal(lc, dim1=-2, dim2=-1).log().sum(-1)
        ua = u @ gain  # (K, D, Dh)
        out = cls(
            const=log_w - 0.5 * (logdet_c + logdet_h) - 0.5 * Dw * LOG_2PI,
            hist_cat=vh.permute(2, 0, 1).reshape(Dh, K * Dh),
            hist_mu=(vh @ mh[..., None]).reshape(K * Dh),
            gain=ua,
            gain_mu=(u @ mx[..., None] - ua @ mh[..., None])[..., 0],
            gain_cat=ua.permute(2, 0, 1).reshape(Dh, K * D),
            whiten=u,
            whiten_cat=u.permute(2, 0, 1).reshape(D, K * D),
            precision=u.transpose(1, 2) @ u,
        )
        return out.to(dtype, device)

    def to(self, dtype: torch.dtype, device: torch.device) -> ConditionalPrior:
        return ConditionalPrior(
            *(getattr(self, f).to(device=device, dtype=dtype).contiguous() for f in _CP_FIELDS)
        )

    def frame(self, history: Tensor, allowed: Tensor | None = None) -> FramePrior:
        """The prior of one frame for histories (B, D_h), pruned to the components whose
        weight b_k(h) is within _PRUNE_NATS of the largest (see FramePrior). allowed: (B, K)
        bool, the components each problem's prior has (stacked groups), default all."""
        K = self.const.shape[0]
        if history.shape[1]:
            z = torch.addmm(-self.hist_mu, history, self.hist_cat).view(history.shape[0], K, -1)
            log_b = self.const - 0.5 * z.square().sum(-1)
        else:
            log_b = self.const.expand(history.shape[0], K).contiguous()
        if allowed is not None:
            log_b = log_b.masked_fill(~allowed, -math.inf)
        return FramePrior(self, history, log_b, log_b.amax(1) - _PRUNE_NATS)

    @classmethod
    def stack(cls, parts: list[ConditionalPrior]) -> ConditionalPrior:
        """The components of several priors over the same windows side by side."""
        dims = {"hist_cat": 1, "gain_cat": 1, "whiten_cat": 1}
        return cls(*(torch.cat([getattr(c, f) for c in parts], dims.get(f, 0)) for f in _CP_FIELDS))

    def full_logits(self, history: Tensor, log_b: Tensor, x: Tensor) -> Tensor:
        """(B, K) log pi_k N(h | .) N(x | mu_k(h), C_k) of every component at x (B, D)."""
        B, D = x.shape
        um = torch.addmm(self.gain_mu.reshape(-1), history, self.gain_cat)
        r = torch.addmm(um, x, self.whiten_cat, beta=-1.0).view(B, -1, D)
        return log_b - 0.5 * r.square().sum(-1)


_CP_FIELDS = (
    "const",
    "hist_cat",
    "hist_mu",
    "gain",
    "gain_mu",
    "gain_cat",
    "whiten",
    "whiten_cat",
    "precision",
)


class FramePrior:
    """One frame's prior over x (D,) for B problems, E_prior(x) = -logsumexp_k(b_k - |r_k|^2/2)
    with r_k = U_k (x - mu_k(h)), restricted to the components that matter.

    Given the history, the component weights b_k(h) = log pi_k N(h | mu_kh, S_khh) are so
    peaked (1.4 components on average within 100 nats of the largest, on real walks) that
    evaluating all K would cost K times the work for nothing. Problem b keeps the components
    with b_k >= thresh_b; the batch evaluates the union of the kept components with one GEMM
    (a component another problem keeps enters problem b with weight -inf). Since b_k bounds
    component k's term at any x, the dropped ones change E_prior by at most
    exp(lse_dropped(b) - log p(x)); `prior_energy` checks that at every evaluation, and where it
    could exceed e^-_SAFE_NATS the selection is widened around the new x (`widen`), so the
    energy stays exact to ~1e-13 whatever the pruning.

    log_b_all: (B, K) b_k(h); thresh: (B,); comps: (S,) the union of kept components;
    log_b: (B, S) their b_k (-inf where problem b dropped k); um: (B, S D) the U_k mu_k(h);
    whiten_cat: (D, S D) the U_k^T side by side; precision: (S, D D); out_lse: (B,) logsumexp
    of each problem's dropped b_k (-inf if none).
    """

    def __init__(self, cond: ConditionalPrior, history: Tensor, log_b_all: Tensor, thresh: Tensor):
        self.cond, self.history, self.log_b_all, self.thresh = cond, history, log_b_all, thresh
        self.parent: tuple[FramePrior, Tensor] | None = None
        self._build()

    def _build(self) -> None:
        c, lb = self.cond, self.log_b_all
        K, D = c.gain_mu.shape
        keep = lb >= self.thresh[:, None]
        comps = keep.any(0).nonzero()[:, 0]
        if comps.numel() > K * _GATHER_FRACTION:
            # copying many components' matrices costs more than evaluating all of them (one
            # GEMV over the K D columns): keep them all, the dropped ones at weight -inf
            comps = torch.arange(K, device=lb.device)
        if comps.numel() == K:  # nothing to prune: no copies
            self.whiten_cat, self.precision = c.whiten_cat, c.precision.view(K, D * D)
            gain_cat, gain_mu = c.gain_cat, c.gain_mu.view(-1)
        else:
            # gathers of whole components (contiguous copies), used through transposed views
            S = comps.numel()
            self.whiten_cat = c.whiten.index_select(0, comps).view(S * D, D).T
            self.precision = c.precision.index_select(0, comps).view(S, D * D)
            gain_cat = c.gain.index_select(0, comps).view(S * D, -1).T
            gain_mu = c.gain_mu.index_select(0, comps).view(-1)
        self.comps = comps
        self.log_b = lb[:, comps].masked_fill(~keep[:, comps], -math.inf)
        self.out_lse = torch.logsumexp(lb.masked_fill(keep, -math.inf), dim=1)
        self.um = torch.addmm(gain_mu, self.history, gain_cat)

    def widen(self, rows: Tensor, x: Tensor) -> None:
        """Re-select the components of the problems `rows` (B,) bool around their poses x."""
        sel = rows.nonzero()[:, 0]
        lse = torch.logsumexp(
            self.cond.full_logits(self.history[sel], self.log_b_all[sel], x[sel]), dim=1
        )
        self.thresh = self.thresh.clone()
        self.thresh[sel] = torch.minimum(self.thresh[sel], lse - _SAFE_NATS - _MARGIN_NATS)
        self._build()
        if self.parent is not None:  # the full batch keeps the wider selection too
            parent, prow = self.parent
            parent.thresh[prow] = torch.minimum(parent.thresh[prow], self.thresh)
            parent._build()

    def select(self, rows: Tensor) -> FramePrior:
        """The problems `rows` (R,) (long) alone; they share the union's matrices."""
        out = FramePrior.__new__(FramePrior)
        out.cond, out.comps = self.cond, self.comps
        out.whiten_cat, out.precision = self.whiten_cat, self.precision
        for name in ("history", "log_b_all", "thresh", "log_b", "out_lse", "um"):
            setattr(out, name, getattr(self, name)[rows])
        out.parent = (self, rows)
        return out


def prior_energy(fp: FramePrior, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """E_prior (B,) at poses x (B, D), exact to ~1e-13, with the whitened residuals r (B, S, D)
    and log joint weights (B, S) of the kept components (what `prior_curvature` needs)."""
    if isinstance(fp, LowRankFrame):
        return fp.energy(x)
    B, D = x.shape
    r = torch.addmm(fp.um, x, fp.whiten_cat, beta=-1.0).view(B, -1, D)
    logits = fp.log_b - 0.5 * r.square().sum(-1)
    lse = torch.logsumexp(logits, dim=1)
    unsafe = ~(lse - fp.out_lse >= _SAFE_NATS)  # NaN-safe: a non-finite x widens nothing
    unsafe &= torch.isfinite(x).all(1)
    if bool(unsafe.any()):
        fp.widen(unsafe, x)
        return prior_energy(fp, x)
    return -lse, r, logits


def prior_curvature(
    fp: FramePrior, e: Tensor, r: Tensor, logits: Tensor, mode: str = "mixture"
) -> tuple[Tensor, Tensor]:
    """Gradient (B, D) and GN matrix (B, D, D) of E_prior from `prior_energy`'s output.

    mode "mixture": the exact gradient sum_k g_k C_k^-1 (x - mu_k) and sum_k g_k C_k^-1 (the
    Hessian of the EM upper bound at x; g_k = p(k | x, h)); "dominant": the residuals of the most
    responsible component alone, U_k* (x - mu_k*), as a plain least-squares term.
    """
    if isinstance(fp, LowRankFrame):
        return fp.curvature(e, r, logits, mode)
    B, S, D = r.shape
    resp = torch.exp(logits + e[:, None])  # p(k | x, h)
    if mode == "mixture" and S == 1:  # (every problem in one component: no copies)
        grad = r.view(B, D) @ fp.whiten_cat.T
        hess = fp.precision.view(1, D, D).expand(B, D, D)
    elif mode == "mixture":
        grad = (resp[..., None] * r).view(B, S * D) @ fp.whiten_cat.T
        hess = (resp @ fp.precision).view(B, D, D)
    elif mode == "dominant":
        k = resp.argmax(1)
        b = torch.arange(B, device=r.device)
        grad = (r[b, k, None, :] @ fp.cond.whiten[fp.comps[k]])[:, 0]
        hess = fp.precision[k].view(B, D, D)
    else:
        raise ValueError(f"unknown prior mode {mode!r}; use 'mixture' or 'dominant'")
    return grad, hess


def prior_terms(fp: FramePrior, x: Tensor, mode: str = "mixture") -> tuple[Tensor, Tensor, Tensor]:
    """E_prior (B,), its gradient (B, D) and GN matrix (B, D, D) at poses x (B, D)."""
    e, r, logits = prior_energy(fp, x)
    return (e, *prior_curvature(fp, e, r, logits, mode))


_PRIOR_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def conditional_prior(
    prior: nn.Module, dim: int, dtype: torch.dtype, device: torch.device
) -> ConditionalPrior:
    """`ConditionalPrior.from_prior`, cached per prior object until its parameters change."""
    if not all(hasattr(prior, a) for a in ("weights", "means", "covariance_matrices")):
        raise TypeError(
            f"solver=gn needs a Gaussian-mixture prior (weights, means, covariance_matrices()), "
            f"got {type(prior).__name__}; use solver=batched (L-BFGS) for other priors"
        )
    token = (dim, dtype, torch.device(device)) + tuple(
        (id(b), b._version) for b in (prior.weights, prior.means)
    )
    hit = _PRIOR_CACHE.get(prior)
    if hit is None or hit[0] != token:
        hit = (token, ConditionalPrior.from_prior(prior, dim, dtype, device))
        _PRIOR_CACHE[prior] = hit
    return hit[1]


def lowrank_conditional(
    prior: nn.Module, dim: int, dtype: torch.dtype, device: torch.device
) -> LowRankConditional:
    """`LowRankConditional.from_prior`, cached per prior object until its parameters change."""
    token = ("lowrank", dim, dtype, torch.device(device)) + tuple(
        (id(b), b._version) for b in (prior.weights, prior.means, prior.loadings)
    )
    hit = _PRIOR_CACHE.get(prior)
    if hit is None or hit[0] != token:
        hit = (token, LowRankConditional.from_prior(prior, dim, dtype, device))
        _PRIOR_CACHE[prior] = hit
    return hit[1]


_STACKED: dict[tuple[int, ...], tuple[list, ConditionalPrior | LowRankConditional]] = {}


def frame_prior(prior: nn.Module, history: Tensor, dim: int) -> FramePrior:
    """The FramePrior of a prior over [x (dim), history] for histories (B, D_h).

    `prior` is a Gaussian mixture or a group of them, one per problem (an object with
    `group_priors`, a list of mixtures, and `groups` (B,), the group of each problem, as
    reconstruct.GroupedPrior): the groups' components are stacked and each problem sees only
    its own group's (the others get weight -inf), so a batch can mix priors (folds).
    """
    dtype, device = history.dtype, history.device
    group_priors = getattr(prior, "group_priors", None) or [prior]
    # diagonal + low-rank covariances (fa, ppca): the joint precision's factors, no pruning
    low_rank = all(hasattr(p, "loadings") and hasattr(p, "noise") for p in group_priors)
    make = lowrank_conditional if low_rank else conditional_prior
    if len(group_priors) == 1:
        return make(group_priors[0], dim, dtype, device).frame(history)
    parts = [make(p, dim, dtype, device) for p in group_priors]
    key = tuple(id(c) for c in parts)
    if key not in _STACKED:
        if len(_STACKED) > 8:
            _STACKED.clear()
        _STACKED[key] = (parts, type(parts[0]).stack(parts))  # parts keep the ids alive
    cond = _STACKED[key][1]
    sizes = torch.as_tensor([c.const.shape[0] for c in parts], device=device)
    owner = torch.repeat_interleave(torch.arange(len(parts), device=device), sizes)
    allowed = owner[None, :] == torch.as_tensor(prior.groups, device=device)[:, None]
    return cond.frame(history, allowed)


@dataclass
class LowRankConditional:
    """A mixture of factor analysers over [x (D), h] as the factors of its joint precisions.

    S_k^-1 = diag(pinv_k) - A_k A_k^T; const: (K,) log pi_k - log|S_k| / 2 - D_w log(2 pi) / 2;
    mu: (K, D_w); pinv: (K, D_w); a: (K, D_w, d); dim: D.
    """

    const: Tensor
    mu: Tensor
    pinv: Tensor
    a: Tensor
    dim: int

    @classmethod
    def from_prior(
        cls, prior: nn.Module, dim: int, dtype: torch.dtype, device: torch.device
    ) -> LowRankConditional:
        """From `prior.weights` (K,), `means` (K, D_w), `loadings` (K, D_w, d) and `noise`
        (K, D_w) or (K,) (isotropic)."""
        f64 = dict(device=device, dtype=torch.float64)
        w, mu = prior.weights.to(**f64), prior.means.to(**f64)
        lam, noise = prior.loadings.to(**f64), prior.noise.to(**f64)
        noise = noise[:, None].expand_as(mu) if noise.ndim == 1 else noise
        pinv = 1.0 / noise
        pw = lam * pinv[..., None]  # Psi^-1 W
        eye = torch.eye(lam.shape[2], **f64)
        chol = torch.linalg.cholesky(eye + lam.transpose(1, 2) @ pw)
        a = torch.linalg.solve_triangular(chol, pw.transpose(1, 2), upper=False).transpose(1, 2)
        logdet = noise.log().sum(1) + 2.0 * torch.diagonal(chol, dim1=-2, dim2=-1).log().sum(-1)
        const = w.log() - 0.5 * logdet - 0.5 * mu.shape[1] * LOG_2PI
        t = [v.to(dtype).contiguous() for v in (const, mu, pinv, a)]
        return cls(*t, dim)

    @classmethod
    def stack(cls, parts: list[LowRankConditional]) -> LowRankConditional:
        """The components of several priors over the same windows side by side."""
        fields = [torch.cat([getattr(c, f) for c in parts]) for f in ("const", "mu", "pinv", "a")]
        return cls(*fields, parts[0].dim)

    def frame(self, history: Tensor, allowed: Tensor | None = None) -> LowRankFrame:
        return LowRankFrame(self, history, allowed)

    def aat(self) -> Tensor:
        """(K, D D) the x-blocks A_kx A_kx^T, computed on first use."""
        if getattr(self, "_aat", None) is None:
            a_x = self.a[:, : self.dim]
            self._aat = (a_x @ a_x.transpose(1, 2)).flatten(1)
        return self._aat


class LowRankFrame:
    """One frame's prior over x (B problems, all K components): with z_k = [x, h] - mu_k,
    E_prior = -logsumexp_k (const_k - (|z_k|^2_pinv - |A_k^T z_k|^2) / 2). The history's part
    is computed once here: base (B, K) = const_k - |z_kh|^2_pinv / 2 (-inf where a problem's
    prior lacks k) and v0 (B, K, d) = A_kh^T z_kh - A_kx^T mu_kx, so an evaluation at x is
    A_kx^T z_kx + A_kh^T z_kh = x A_x + v0 (one GEMV) and a few ops on (B, K, D)."""

    def __init__(self, cond: LowRankConditional, history: Tensor, allowed: Tensor | None = None):
        self.cond = cond
        if history is None:  # (select)
            return
        D, K, d = cond.dim, cond.mu.shape[0], cond.a.shape[2]
        self.mu_x, self.pinv_x, self.a_x = cond.mu[:, :D], cond.pinv[:, :D], cond.a[:, :D]
        self.a_cat = self.a_x.permute(1, 0, 2).reshape(D, K * d)  # [A_1x A_2x ...]
        zh = history[:, None, :] - cond.mu[:, D:]  # (B, K, D_h)
        base = cond.const - 0.5 * (zh.square() * cond.pinv[:, D:]).sum(-1)
        self.base = base if allowed is None else base.masked_fill(~allowed, -math.inf)
        vh = (zh[..., None, :] @ cond.a[:, D:])[..., 0, :]  # (B, K, d)
        self.v0 = vh - (self.mu_x[:, None, :] @ self.a_x)[:, 0]

    def select(self, rows: Tensor) -> LowRankFrame:
        """The problems `rows` (R,) (long) alone."""
        out = LowRankFrame(self.cond, None)  # type: ignore[arg-type]
        out.mu_x, out.pinv_x, out.a_x, out.a_cat = self.mu_x, self.pinv_x, self.a_x, self.a_cat
        out.base, out.v0 = self.base[rows], self.v0[rows]
        return out

    def energy(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """E_prior (B,) at x (B, D), exact, with [z_kx, A_k^T z_k] (B, K, D + d) and the
        components' log joint densities (B, K) (what `curvature` needs)."""
        B, K = self.base.shape
        zx = x[:, None, :] - self.mu_x
        v = (x @ self.a_cat).view(B, K, -1) + self.v0
        logits = self.base - 0.5 * ((zx.square() * self.pinv_x).sum(-1) - v.square().sum(-1))
        return -torch.logsumexp(logits, dim=1), torch.cat([zx, v], dim=-1), logits

    def curvature(
        self, e: Tensor, zv: Tensor, logits: Tensor, mode: str = "mixture"
    ) -> tuple[Tensor, Tensor]:
        """Gradient (B, D) and GN matrix (B, D, D) of E_prior, as `prior_curvature`: C_k^-1 =
        diag(pinv_kx) - A_kx A_kx^T; the matrix leaves out components of responsibility under
        1e-12 in every problem (it is a model; the gradient is exact)."""
        B, K = logits.shape
        D = self.mu_x.shape[1]
        zx, v = zv[..., :D], zv[..., D:]
        resp = torch.exp(logits + e[:, None])  # p(k | x, h)
        if mode == "dominant":
            resp = torch.nn.functional.one_hot(resp.argmax(1), K).to(resp.dtype)
        elif mode != "mixture":
            raise ValueError(f"unknown prior mode {mode!r}; use 'mixture' or 'dominant'")
        grad = ((resp[..., None] * zx) * self.pinv_x).sum(1) - (resp[..., None] * v).view(
            B, -1
        ) @ self.a_cat.T
        diag = torch.diag_embed(resp @ self.pinv_x)
        sel = (resp > 1e-12).any(0).nonzero()[:, 0]
        if sel.numel() > _GATHER_FRACTION * K:  # (many problems, many components) one GEMM
            return grad, diag - (resp @ self.aat()).view(B, D, D)
        ag = self.a_x.index_select(0, sel) * resp[:, sel].sqrt()[..., None, None]  # (B,S,D,d)
        ag = ag.permute(0, 2, 1, 3).reshape(B, D, -1)
        return grad, diag - ag @ ag.transpose(1, 2)

    def aat(self) -> Tensor:
        """(K, D D) the A_kx A_kx^T, computed on first use (and kept with the prior)."""
        return self.cond.aat()
