"""Batched Gauss-Newton / Levenberg-Marquardt for the per-frame MAP problem (`recon=gn`).

The per-frame energy of `motionprior.recon.reconstructor.FrameEnergy`,

    E(q) = 1/2 |rho(q)|^2 + lambda_p E_prior(x(q)),

has a least-squares marker term (rho: marker position residuals sqrt(w) (p - c) / sigma_p and
orientation residuals sqrt(w) log(R_c^T R_m) / sigma_r) and a Gaussian-mixture prior over the
window [x_t, h], h = the previous poses (fixed). Both have cheap second-order structure:

* Markers. Perturbing joint a's rotation vector by d turns everything below it by the world
  angular vector W_a d (W_a = G_a J_r(theta_a)), so d p_m / d theta_a = -[p_m - p_a]_x W_a and
  d r_m / d theta_a = J_r^-1(r_m) R_m^T W_a for the joints a at or above marker m's joint, and
  d p_m / d root = I. `marker_residuals` / `marker_jacobian` build rho and its Jacobian with a
  few batched products per problem (no loop over markers or joints).

* Large residuals. Where the markers and the prior disagree (a coarse prior, tight sigmas),
  the part of the position term's Hessian that Gauss-Newton drops, sum_m lambda_m . d^2 p_m,
  is as large as the curvature the prior gives the directions the markers barely see (e.g.
  neck against head): plain GN then overshoots there and converges linearly (5-7 steps a frame
  on the held-out walk of the tests). `marker_position_hessian` computes that part exactly
  (closed form, tested against autograd), so the steps are Newton steps for the marker
  positions and converge in 1-2 (the orientation term's part, ~10x smaller in norm on the
  same frames, is left out). Where Newton's matrix is not positive definite once damped, the
  step falls back to the GN matrix; without a prior (IK) it is not used, since unobserved
  directions would then drift.

* Prior. With h fixed, p([x, h]) = sum_k pi_k N(h | mu_kh, S_khh) N(x | mu_k(h), C_k): a mixture
  of the conditionals of x given h. C_k = S_kxx - S_kxh S_khh^-1 S_khx does not depend on h, so
  its whitening factor U_k (C_k^-1 = U_k^T U_k) is computed once per prior (`ConditionalPrior`,
  cached); per frame only the conditional means mu_k(h) and the log-weights b_k(h) change
  (`FramePrior`). Then E_prior = -logsumexp_k (b_k - |U_k (x - mu_k)|^2 / 2) exactly (up to
  round-off it is -prior.log_prob([x, h])), its gradient is sum_k g_k C_k^-1 (x - mu_k) with the
  responsibilities g_k = p(k | x, h), and the matrix used is sum_k g_k C_k^-1: the Hessian of
  the EM (Jensen) upper bound of E_prior at x, i.e. the exact Hessian minus its positive
  semi-definite between-component scatter, so always positive definite. With one dominant
  component (the usual case) this is the plain GN term of that component's whitened residuals
  U_k (x - mu_k); where several compete the gradient stays exact, so the solver still converges
  to a stationary point of the true energy. `mode="dominant"` (the dominant component's
  residuals alone) is kept for comparison: on real walks both give the same iterates, because
  given the history the responsibilities are one-hot (bench/bench_gn.py measures it).

* Pruning. b_k(h) is so peaked (1.4 components on average within 100 nats of the largest on
  real walks, of K = 50) that each frame evaluates only the components near the top, with a
  bound check at every evaluation that widens the selection where the dropped ones could
  matter (`FramePrior`): the prior costs ~K times less and stays exact. A batch may mix
  priors (one per group of sequences, `frame_prior`).

* Root tilt. x = [log(tilt(R_root)), joint rotvecs]: the tilt block's derivative through
  split_heading is a closed-form 3x3 matrix (`tilt_jacobian`).

Each iteration solves (H + lambda diag H_GN) delta = -g, H = J^T J + H_pos + lambda_p S^T H_x S
and g = J^T rho + lambda_p S^T grad_x (S = dx/dq), for every problem with one batched Cholesky,
and accepts the step only where the true energy E decreases (FrameEnergy's value to round-off;
tested). Each problem has its own damping (Nielsen's gain-ratio rule) and stops on its own:
when an accepted step gained less than tolerance_change nats, or (mildly damped) its gain
matched the model's prediction to within tolerance_change (it reached the model's minimum, so
what is left is of the order of the mismatch, and no new linearisation is needed), or the
model predicts less than tolerance_change, or max |dE/dq| falls under tolerance_grad, or the
budget `max_iter` is spent. Only the problems still running are evaluated (and linearised).
The returned energy is never above the starting one.
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from motionprior.ops.so3 import heading_rotation, so3_log
from motionprior.recon.energy import MarkerModel, skew

if TYPE_CHECKING:
    from motionprior.recon.reconstructor import FrameEnergy, ReconConfig

__all__ = [
    "ConditionalPrior",
    "FramePrior",
    "GNResult",
    "MarkerResiduals",
    "conditional_prior",
    "exp_and_right_jacobian",
    "frame_prior",
    "inverse_right_jacobian",
    "marker_jacobian",
    "marker_position_hessian",
    "marker_residuals",
    "prior_curvature",
    "prior_energy",
    "prior_terms",
    "residual_energy",
    "solve_frame",
    "tilt_jacobian",
]

LOG_2PI = math.log(2.0 * math.pi)
#: a step that moves no coordinate of q by this much (radians, metres) is numerically nothing
_STEP_TOL = 1e-7
#: the step's gain matching the model's prediction only means the model's minimum is reached
#: if the damping is mild: the "matched" stop needs lambda under this
_MATCH_LAM = 1e-3


# ---------------------------------------------------------------------------------- geometry
def inverse_right_jacobian(phi: Tensor) -> Tensor:
    """(..., 3) rotation vectors -> (..., 3, 3) J_r^-1(phi): Log(Exp(phi) Exp(d)) ~ phi + J_r^-1 d.

    J_r^-1 = I + [phi]_x / 2 + (1 / t^2 - (1 + cos t) / (2 t sin t)) [phi]_x^2, t = |phi|; the
    last factor uses its Taylor series 1/12 + t^2/720 near 0 (residuals are small angles).
    """
    t2 = (phi * phi).sum(-1, keepdim=True).unsqueeze(-1)
    small = t2 < 1e-8
    t2s = torch.where(small, torch.ones_like(t2), t2)
    t = t2s.sqrt()
    c = torch.where(
        small, 1.0 / 12.0 + t2 / 720.0, 1.0 / t2s - (1.0 + torch.cos(t)) / (2.0 * t * torch.sin(t))
    )
    k = skew(phi)
    return torch.eye(3, dtype=phi.dtype, device=phi.device) + 0.5 * k + c * (k @ k)


def exp_and_right_jacobian(theta: Tensor) -> tuple[Tensor, Tensor]:
    """(..., 3) rotation vectors -> Exp(theta) and J_r(theta), both (..., 3, 3), from one skew
    matrix K: Exp = I + sin t / t K + (1 - cos t) / t^2 K^2, J_r = I - (1 - cos t) / t^2 K +
    (t - sin t) / t^3 K^2 (Taylor series near 0). The same values as roma.rotvec_to_rotmat and
    motionprior.recon.energy.right_jacobian, in half the operations."""
    t2 = (theta * theta).sum(-1, keepdim=True).unsqueeze(-1)
    small = t2 < 1e-8
    t2s = torch.where(small, torch.ones_like(t2), t2)
    t = t2s.sqrt()
    s, c = torch.sin(t), torch.cos(t)
    a = torch.where(small, 1.0 - t2 / 6.0, s / t)
    b = torch.where(small, 0.5 - t2 / 24.0, (1.0 - c) / t2s)
    d = torch.where(small, 1.0 / 6.0 - t2 / 120.0, (t - s) / (t2s * t))
    k = skew(theta)
    kk = k @ k
    eye = torch.eye(3, dtype=theta.dtype, device=theta.device)
    return eye + a * k + b * kk, eye - b * k + d * kk


@dataclass
class MarkerResiduals:
    """Whitened marker residuals of B problems (and what their Jacobian needs).

    res: (B, R) with R = 3 M (positions) [+ 3 M (orientations)], so E_lik = |res|^2 / 2.
    jac: (B, R, n_q) d res / d q, or None until `marker_jacobian` fills it.
    local: (B, J, 3, 3) local rotations; w: (B, n_rot, 3, 3) the W_a of the joints in q;
    pos: (B, J, 3) joint positions; mp, mr: (B, M, 3), (B, M, 3, 3) markers; dev: (B, M, 3)
    orientation deviations log(R_c^T R_m) or None; sw: (B, M, 1) sqrt(weight); g_index:
    (B, n_rot, 3, 3) global rotations of the joints in q; c_pos: (B, M, 3) the targets.
    """

    res: Tensor
    jac: Tensor | None
    local: Tensor
    w: Tensor
    pos: Tensor
    mp: Tensor
    mr: Tensor
    dev: Tensor | None
    sw: Tensor
    g_index: Tensor
    c_pos: Tensor


def marker_residuals(
    model: MarkerModel,
    q: Tensor,
    c_pos: Tensor,
    c_rot: Tensor | None,
    weight: Tensor,
    sigma_p: float,
    sigma_r: float,
    use_rot: bool,
    offsets: Tensor,
    jacobian: bool = True,
) -> MarkerResiduals:
    """Residuals sqrt(w) (p_m - c_m) / sigma_p, sqrt(w) log(R_c^T R_m) / sigma_r [and d / dq].

    q: (B, n_q); c_pos: (B, M, 3); c_rot: (B, M, 3, 3) or None; weight: (B, M);
    offsets: (B, J, 3) bone offsets of these B problems. One FK pass.
    """
    B = q.shape[0]
    rots, jr = exp_and_right_jacobian(q[:, 3:].reshape(B, -1, 3))
    local = model.fixed.expand(B, *model.fixed.shape).index_copy(1, model.index, rots)
    pos, glob = model.fk(q[:, :3], local, offsets)
    mp, mr = model.markers(pos, glob)  # (B, M, 3), (B, M, 3, 3)
    sw = weight.sqrt().unsqueeze(-1)  # (B, M, 1)
    rp = sw * (mp - c_pos) / sigma_p
    dev = None
    if use_rot and c_rot is not None:
        dev = so3_log(c_rot.transpose(-1, -2) @ mr)
        res = torch.cat([rp.flatten(1), (sw * dev / sigma_r).flatten(1)], dim=1)
    else:
        res = rp.flatten(1)
    g_index = glob[:, model.index]
    w = g_index @ jr  # (B, n_rot, 3, 3)
    out = MarkerResiduals(res, None, local, w, pos, mp, mr, dev, sw, g_index, c_pos)
    if jacobian:
        out.jac = marker_jacobian(model, out, sigma_p, sigma_r)
    return out


def marker_jacobian(
    model: MarkerModel, s: MarkerResiduals, sigma_p: float, sigma_r: float
) -> Tensor:
    """(B, R, n_q) d res / d q from the FK state of `marker_residuals`.

    Position rows: root translation I; joint a: -[p_m - p_a]_x W_a = -[p_m]_x W_a + [p_a]_x W_a,
    i.e. one (3M x 3) @ (3 x 3 n_rot) product per problem plus a term shared by all markers.
    Orientation rows: J_r^-1(dev_m) R_m^T W_a, one (3M x 3) @ (3 x 3 n_rot) product. Both are
    masked by which joints lie at or above the marker's joint (and by sqrt(weight)).
    """
    B, M = s.mp.shape[:2]
    w, n_rot = s.w, s.w.shape[1]
    n_q = 3 + 3 * n_rot
    rows = 3 * M if s.dev is None else 6 * M
    jac = s.res.new_zeros(B, rows, n_q)
    w_cat = w.transpose(1, 2).reshape(B, 3, 3 * n_rot)  # [W_0 W_1 ...] side by side
    below = model.below[None, :, None, :, None]  # (1, M, 1, n_rot, 1)
    jp = skew(s.mp).reshape(B, 3 * M, 3) @ w_cat  # (B, 3M, 3 n_rot): [p_m]_x W_a
    pw = (skew(s.pos[:, model.index]) @ w).transpose(1, 2).reshape(B, 1, 3, 3 * n_rot)
    jp = (pw - jp.view(B, M, 3, 3 * n_rot)).view(B, M, 3, n_rot, 3)
    jp = jp * (below * (s.sw / sigma_p)[..., None, None])
    pos_rows = jac[:, : 3 * M].view(B, M, 3, n_q)
    pos_rows[..., 3:] = jp.reshape(B, M, 3, 3 * n_rot)
    eye = torch.eye(3, dtype=jac.dtype, device=jac.device) / sigma_p
    pos_rows[..., :3] = s.sw[..., None] * eye
    if s.dev is not None:
        # R_c^T R_m' = (R_c^T R_m) Exp(R_m^T omega), so d dev = J_r^-1(dev) R_m^T omega
        lhs = inverse_right_jacobian(s.dev) @ s.mr.transpose(-1, -2)  # (B, M, 3, 3)
        jr = (lhs.reshape(B, 3 * M, 3) @ w_cat).view(B, M, 3, n_rot, 3)
        jr = jr * (below * (s.sw / sigma_r)[..., None, None])
        jac[:, 3 * M :].view(B, M, 3, n_q)[..., 3:] = jr.reshape(B, M, 3, 3 * n_rot)
    return jac


_ANCESTORS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _ancestors(model: MarkerModel) -> Tensor:
    """(3 n_rot, 3 n_rot) 1 in the 3x3 block (a, b) where joint b of q is a strict ancestor of
    joint a, else 0."""
    if model not in _ANCESTORS:
        parents = model.fk.skeleton.parents
        index = model.index.tolist()
        anc = torch.zeros(len(index), len(index), dtype=model.below.dtype)
        slot = {j: i for i, j in enumerate(index)}
        for a, j in enumerate(index):
            j = parents[j]
            while j >= 0:
                if j in slot:
                    anc[a, slot[j]] = 1.0
                j = parents[j]
        anc = anc.repeat_interleave(3, 0).repeat_interleave(3, 1)
        _ANCESTORS[model] = anc.to(model.below.device)
    return _ANCESTORS[model]


def _tree_order(model: MarkerModel) -> bool:
    """Whether every joint of q comes after its ancestors in q (the usual case)."""
    return bool((model.index[1:] > model.index[:-1]).all())


def _left_jacobian_transpose_derivative(theta: Tensor, v: Tensor) -> Tensor:
    """(..., 3, 3) d (J_l(theta)^T v) / d theta for rotation vectors theta and vectors v (..., 3).

    J_l^T v = v - b theta x v + c theta x (theta x v), b = (1 - cos t) / t^2, c = (t - sin t)
    / t^3, so the derivative is -beta (theta x v) theta^T + b [v]_x + gamma (theta (theta.v) -
    t^2 v) theta^T + c (theta v^T + (theta.v) I - 2 v theta^T), with beta = b'(t) / t and
    gamma = c'(t) / t (Taylor series near 0).
    """
    t2 = (theta * theta).sum(-1, keepdim=True)
    small = t2 < 1e-6
    t2s = torch.where(small, torch.ones_like(t2), t2)
    t = t2s.sqrt()
    s, co = torch.sin(t), torch.cos(t)
    b = torch.where(small, 0.5 - t2 / 24.0, (1.0 - co) / t2s)
    c = torch.where(small, 1.0 / 6.0 - t2 / 120.0, (t - s) / (t2s * t))
    t4 = t2s * t2s
    beta = torch.where(small, -1.0 / 12.0 + t2 / 180.0, (t * s - 2.0 * (1.0 - co)) / t4)
    gamma = torch.where(
        small, -1.0 / 60.0 + t2 / 1260.0, (t * (1.0 - co) - 3.0 * (t - s)) / (t4 * t)
    )
    tv = (theta * v).sum(-1, keepdim=True)
    txv = torch.cross(theta, v, dim=-1)
    outer = lambda x, y: x[..., :, None] * y[..., None, :]  # noqa: E731
    eye = torch.eye(3, dtype=theta.dtype, device=theta.device)
    return (
        outer(-beta * txv + gamma * (theta * tv - t2 * v), theta)
        + b[..., None] * skew(v)
        + c[..., None] * (outer(theta, v) + tv[..., None] * eye - 2.0 * outer(v, theta))
    )


def marker_position_hessian(
    model: MarkerModel,
    q: Tensor,
    s: MarkerResiduals,
    weight: Tensor,
    sigma_p: float,
    lower: bool = False,
) -> Tensor:
    """(B, n_q - 3, n_q - 3) the second-order part sum_m lambda_m . d^2 p_m / dq^2 of the
    position term's Hessian (lambda_m = w_m (p_m - c_m) / sigma_p^2), which Gauss-Newton drops,
    over the rotation vectors of q (it is 0 in the root position). lower=True: only the lower
    triangle is right (what a Cholesky factorisation reads), when the joints of q are in tree
    order (parents first), which saves a pass.

    It matters where the markers and the prior disagree (large residuals in directions the
    markers barely see). With Q_a = sum_{m below a} [r_ma]_x [lambda_m]_x (r_ma = p_m - p_a)
    and W the joints' angular Jacobians: block (a, b) is W_a^T Q_a W_b when b is a strict
    ancestor of a (rotating b turns a's whole subtree), its transpose the other way round, 0
    for joints on different branches, and W_a^T Q_a^T W_a + d(J_l(theta_a)^T v_a) / d theta_a
    on the diagonal (v_a = G_parent^T tau_a, the torque of a's markers in the parent frame).
    """
    B, M = s.mp.shape[:2]
    w, n_rot = s.w, s.w.shape[1]
    theta = q[:, 3:].reshape(B, n_rot, 3)
    lam = weight[..., None] * (s.mp - s.c_pos) / sigma_p**2  # (B, M, 3)
    below = model.below  # (M, n_rot)
    p_a = s.pos[:, model.index]  # (B, n_rot, 3)
    # Q_a = sum_m below (lambda_m r_ma^T - (r_ma . lambda_m) I)
    lam_a = torch.einsum("ma,bmi->bai", below, lam)
    lp = torch.einsum("ma,bmi,bmj->baij", below, lam, s.mp)
    q_a = lp - lam_a[..., :, None] * p_a[..., None, :]
    tr = torch.diagonal(q_a, dim1=-2, dim2=-1).sum(-1)
    q_a = q_a - tr[..., None, None] * torch.eye(3, dtype=lam.dtype, device=lam.device)
    wt = w.transpose(-1, -2)
    wq = wt @ q_a  # (B, n_rot, 3, 3)
    # every block W_a^T Q_a W_b in one product, kept where b is a strict ancestor of a
    w_cat = w.transpose(1, 2).reshape(B, 3, 3 * n_rot)  # [W_0 W_1 ...]
    anc = _ancestors(model)
    h = (wq.reshape(B, 3 * n_rot, 3) @ w_cat) * anc
    lower = lower and bool(_tree_order(model))
    if not lower:  # (joints of q not in tree order) the other triangle too
        h = h + h.transpose(1, 2)
    # torque of the markers below a (positions only), in a's parent frame
    tau = torch.einsum("ma,bmi->bai", below, torch.cross(s.mp, lam, dim=-1)) - torch.cross(
        p_a, lam_a, dim=-1
    )
    v = (s.local[:, model.index] @ s.g_index.transpose(-1, -2) @ tau[..., None])[..., 0]
    diag = wt @ q_a.transpose(-1, -2) @ w + _left_jacobian_transpose_derivative(theta, v)
    blocks = h.view(B, n_rot, 3, n_rot, 3).diagonal(dim1=1, dim2=3)  # (B, 3, 3, n_rot) view
    blocks += diag.permute(0, 2, 3, 1)
    return h


# -------------------------------------------------------------------------------------- prior
#: a frame starts with the components whose weight b_k(h) is within this many nats of the
#: largest: on real walks the poses sit 20-35 nats under it, and one or two components qualify
_PRUNE_NATS = 100.0
#: dropped components may change E_prior by at most e^-_SAFE_NATS (~1e-13) at any evaluation
_SAFE_NATS = 30.0
#: where that bound fails, the selection is widened to the components within _SAFE_NATS +
#: _MARGIN_NATS of the log-density at the new x, so E_prior may rise this much before the next
_MARGIN_NATS = 50.0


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
        if comps.numel() == K:  # nothing to prune: no copies
            self.whiten_cat, self.precision = c.whiten_cat, c.precision.view(K, D * D)
            gain_cat, gain_mu = c.gain_cat, c.gain_mu.view(-1)
        else:
            self.whiten_cat = c.whiten_cat.view(D, K, D)[:, comps].reshape(D, -1)
            self.precision = c.precision[comps].view(-1, D * D)
            dh = c.gain_cat.shape[0]
            gain_cat = c.gain_cat.view(dh, K, D)[:, comps].reshape(dh, comps.numel() * D)
            gain_mu = c.gain_mu[comps].view(-1)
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


_STACKED: dict[tuple[int, ...], tuple[list[ConditionalPrior], ConditionalPrior]] = {}


def frame_prior(prior: nn.Module, history: Tensor, dim: int) -> FramePrior:
    """The FramePrior of a prior over [x (dim), history] for histories (B, D_h).

    `prior` is a Gaussian mixture or a group of them, one per problem (an object with
    `group_priors`, a list of mixtures, and `groups` (B,), the group of each problem, as
    reconstruct.GroupedPrior): the groups' components are stacked and each problem sees only
    its own group's (the others get weight -inf), so a batch can mix priors (folds).
    """
    dtype, device = history.dtype, history.device
    group_priors = getattr(prior, "group_priors", None)
    if group_priors is None:
        return conditional_prior(prior, dim, dtype, device).frame(history)
    if len(group_priors) == 1:
        return conditional_prior(group_priors[0], dim, dtype, device).frame(history)
    parts = [conditional_prior(p, dim, dtype, device) for p in group_priors]
    key = tuple(id(c) for c in parts)
    if key not in _STACKED:
        if len(_STACKED) > 8:
            _STACKED.clear()
        _STACKED[key] = (parts, ConditionalPrior.stack(parts))  # parts keep the ids alive
    cond = _STACKED[key][1]
    sizes = torch.as_tensor([c.const.shape[0] for c in parts], device=device)
    owner = torch.repeat_interleave(torch.arange(len(parts), device=device), sizes)
    allowed = owner[None, :] == torch.as_tensor(prior.groups, device=device)[:, None]
    return cond.frame(history, allowed)


# ------------------------------------------------------------------------------------- solver
@dataclass
class GNResult:
    """x: (B, n_q) solutions; f: (B,) energies at x; n_iter: (B,) trial steps evaluated;
    converged: (B,) stopped on a tolerance rather than on the budget."""

    x: Tensor
    f: Tensor
    n_iter: Tensor
    converged: Tensor


@dataclass
class _Problems:
    """The per-frame data of the problems being solved (rows of the FrameSolver's batch)."""

    c_pos: Tensor
    c_rot: Tensor | None
    weight: Tensor
    offsets: Tensor
    prior: FramePrior | None

    def select(self, rows: Tensor) -> _Problems:
        return _Problems(
            self.c_pos[rows],
            None if self.c_rot is None else self.c_rot[rows],
            self.weight[rows],
            self.offsets[rows],
            None if self.prior is None else self.prior.select(rows),
        )


@dataclass
class _Point:
    """The energy E (B,) at q and the intermediates its gradient and GN matrix reuse."""

    e: Tensor
    q: Tensor
    markers: MarkerResiduals
    tilt: tuple[Tensor, ...] | None = None
    prior: tuple[Tensor, Tensor, Tensor] | None = None

    def select(self, rows: Tensor) -> _Point:
        m = self.markers
        fields = {f.name: getattr(m, f.name) for f in dataclasses.fields(m)}
        markers = MarkerResiduals(**{k: None if v is None else v[rows] for k, v in fields.items()})
        return _Point(
            self.e[rows],
            self.q[rows],
            markers,
            None if self.tilt is None else tuple(t[rows] for t in self.tilt),
            None if self.prior is None else tuple(t[rows] for t in self.prior),
        )


def _evaluate(model: MarkerModel, p: _Problems, q: Tensor, cfg: ReconConfig) -> _Point:
    """E(q) (B,): one FK pass, the marker residuals and the prior's mixture at x(q)."""
    m = marker_residuals(
        model,
        q,
        p.c_pos,
        p.c_rot,
        p.weight,
        cfg.sigma_p,
        cfg.sigma_r,
        cfg.use_orientation,
        p.offsets,
        jacobian=False,
    )
    pt = _Point(0.5 * m.res.square().sum(1), q, m)
    if p.prior is not None:
        pt.tilt = _tilt(m.local[:, 0])
        x = torch.cat([pt.tilt[0], q[:, 6:]], dim=1)
        pt.prior = prior_energy(p.prior, x)
        pt.e = pt.e + cfg.prior_weight * pt.prior[0]
    return pt


def _curvature(
    model: MarkerModel, p: _Problems, pt: _Point, cfg: ReconConfig, mode: str
) -> tuple[Tensor, Tensor, Tensor]:
    """Gradient g (B, n_q), GN matrix H (B, n_q, n_q) and the second-order part of the marker
    positions' Hessian (B, n_q, n_q) (`marker_position_hessian`) at an evaluated point."""
    m = pt.markers
    # with a prior every direction has curvature; without one (IK) the markers leave some
    # unobserved, where the second-order part (indefinite, tiny) would only push the pose
    # along directions the energy does not see, frame after frame: plain GN there
    B, n = pt.q.shape
    if p.prior is not None:  # (only its lower triangle: the Cholesky factorisation's part)
        h2 = marker_position_hessian(model, pt.q, m, p.weight, cfg.sigma_p, lower=True)
    else:
        h2 = pt.q.new_zeros(B, n - 3, n - 3)
    jac = marker_jacobian(model, m, cfg.sigma_p, cfg.sigma_r)
    jt = jac.transpose(1, 2)
    g = (jt @ m.res[..., None])[..., 0]
    h = jt @ jac
    if p.prior is not None:
        a = _tilt_jacobian(*pt.tilt, m.w[:, 0])
        gx, hx = prior_curvature(p.prior, *pt.prior, mode)
        lam = cfg.prior_weight
        # chain rule through S = d x / d q[3:] = blockdiag(A, I): S^T H_x S is H_x but for
        # A^T on the tilt rows and A on the tilt columns
        at = a.transpose(1, 2)
        g[:, 3:6] += lam * (at @ gx[:, :3, None])[..., 0]
        g[:, 6:] += lam * gx[:, 3:]
        h[:, 3:, 3:].add_(hx, alpha=lam)
        rows = at @ hx[:, :3]  # (B, 3, D): A^T H_x[tilt, :]
        h[:, 3:6, 3:] += lam * (rows - hx[:, :3])
        h[:, 6:, 3:6] += lam * (hx[:, 3:, :3] @ a - hx[:, 3:, :3])
        h[:, 3:6, 3:6] += lam * (rows[:, :, :3] @ a - rows[:, :, :3])
    return g, h, h2


@torch.no_grad()
def solve_frame(
    energy: FrameEnergy,
    q: Tensor,
    c_pos: Tensor,
    c_rot: Tensor | None,
    weight: Tensor,
    history: Tensor,
    prior: nn.Module | None,
    cfg: ReconConfig,
    max_iter: int,
    mode: str = "mixture",
) -> GNResult:
    """Minimise the FrameEnergy of B problems from q (B, n_q) by damped Gauss-Newton.

    energy: the FrameEnergy (its MarkerModel and per-sequence offsets are used); c_pos (B, M, 3)
    marker targets (0 where missing), c_rot (B, M, 3, 3) or None, weight (B, M) (0: missing),
    history (B, k D) the previous poses newest first, prior: the mixture over [x, history] or
    None (plain IK). The energy (sigma_p, sigma_r, use_orientation, prior_weight) is the
    FrameEnergy's, from its Reconstructor's config, so that steps are accepted on exactly the
    value L-BFGS minimises; cfg (a ReconConfig) gives the solver settings: damping, the initial
    lambda; tolerance_change, the energy change, model mismatch and step size under which a
    problem stops; tolerance_grad, the max |dE/dq| under which it stops. max_iter: trial steps
    per problem. mode: the prior's GN model ("mixture" or "dominant", see prior_curvature).
    Returns a GNResult: x (B, n_q), f (B,) = E(x) <= E(q), n_iter (B,), converged (B,).
    """
    model: MarkerModel = energy.model
    # the energy's settings with this call's solver settings
    cfg = dataclasses.replace(
        energy.r.config,
        **{f: getattr(cfg, f) for f in ("damping", "tolerance_change", "tolerance_grad")},
    )
    B, n = q.shape
    fp = None
    if prior is not None:
        fp = frame_prior(prior, history.to(q.dtype), n - 3)
    full = _Problems(c_pos, c_rot, weight, energy.offsets, fp)
    x_out = q.detach().clone()
    it_out = torch.zeros(B, dtype=torch.long, device=q.device)
    conv_out = torch.zeros(B, dtype=torch.bool, device=q.device)

    rows = torch.arange(B, device=q.device)  # the problems still running
    p, x = full, x_out.clone()
    pt = _evaluate(model, p, x, cfg)
    e = pt.e
    f_out = e.clone()
    g, h, h2 = _curvature(model, p, pt, cfg, mode)
    lam = torch.full_like(e, cfg.damping)
    nu = torch.full_like(e, 2.0)
    n_it = torch.zeros_like(it_out)
    conv = g.abs().amax(1) <= cfg.tolerance_grad
    done = conv | ~torch.isfinite(e)
    ftol, xtol = cfg.tolerance_change, _STEP_TOL
    for _ in range(max_iter + 1):
        if done.any():  # write the finished problems back and drop them from the work set
            fin = done.nonzero()[:, 0]
            x_out[rows[fin]], f_out[rows[fin]] = x[fin], e[fin]
            it_out[rows[fin]], conv_out[rows[fin]] = n_it[fin], conv[fin]
            keep = (~done).nonzero()[:, 0]
            rows = rows[keep]
            if rows.numel() == 0:
                break
            p = full.select(rows)
            x, e, g, h, h2, lam, nu, n_it = (t[keep] for t in (x, e, g, h, h2, lam, nu, n_it))
        if bool((n_it >= max_iter).all()):
            break
        # Marquardt damping lam diag(H): invariant to the units of q (metres, radians)
        d = torch.diagonal(h, dim1=1, dim2=2)
        d = d.clamp_min(1e-9 * d.amax(1, keepdim=True)) + 1e-12
        # Newton's matrix (GN + the positions' second-order part) where it is positive
        # definite once damped, else the GN matrix, which always is
        a = h.clone()
        a[:, 3:, 3:] += h2
        a.diagonal(dim1=1, dim2=2).add_(lam[:, None] * d)
        chol, info = torch.linalg.cholesky_ex(a)
        newton = info == 0
        if not bool(newton.all()):
            a_gn = h.clone()
            a_gn.diagonal(dim1=1, dim2=2).add_(lam[:, None] * d)
            chol_gn, info = torch.linalg.cholesky_ex(a_gn)
            chol = torch.where(newton[:, None, None], chol, chol_gn)
            info = torch.where(newton, 0, info)
        step = -torch.cholesky_solve(g[..., None], chol)[..., 0]
        ok = (info == 0) & torch.isfinite(step).all(1)
        step = torch.where(ok[:, None], step, torch.zeros_like(step))
        # decrease the damped quadratic model predicts: -g.s - s.A.s / 2 = (lam s.D.s - g.s) / 2
        pred = 0.5 * (lam * (d * step.square()).sum(1) - (g * step).sum(1))
        # nothing left to gain (and the damping is mild, so the model is near the plain GN one)
        stall = ok & (pred < ftol) & (lam < 1.0)
        if bool(stall.all()):
            conv = done = stall
            continue
        pt = _evaluate(model, p, x + step, cfg)
        n_it += 1
        better = ok & ~stall & torch.isfinite(pt.e) & (pt.e < e)
        gain = (e - pt.e) / pred.clamp_min(1e-300)
        lam_used = lam
        # Nielsen's rule: shrink lam by up to 3x where the model predicted well, else grow it
        shrink = torch.clamp(1.0 - (2.0 * gain - 1.0) ** 3, min=1.0 / 3.0)
        lam = torch.where(better, lam * shrink, lam.clamp_min(1e-9) * nu)  # damping 0 works
        nu = torch.where(better, torch.full_like(nu, 2.0), 2.0 * nu)
        # converged, with no new linearisation: an accepted step that gained little, moved
        # little, or whose gain the (mildly damped) quadratic model predicted to within ftol --
        # the step went to the model's minimum, so what the true energy has left is of the
        # order of that mismatch
        gained = e - pt.e
        matched = ((gained - pred).abs() < ftol) & (lam_used <= _MATCH_LAM)
        small = better & ((gained < ftol) | matched | (step.abs().amax(1) < xtol))
        tiny = ok & ~better & (step.abs().amax(1) < xtol) & (lam < 1.0)
        x = torch.where(better[:, None], pt.q, x)
        e = torch.where(better, pt.e, e)
        conv = stall | small | tiny
        go_on = better & ~conv
        if bool(go_on.all()):  # the accepted points that need a new linearisation
            g, h, h2 = _curvature(model, p, pt, cfg, mode)
        elif bool(go_on.any()):  # (only those)
            idx = go_on.nonzero()[:, 0]
            g[idx], h[idx], h2[idx] = _curvature(model, p.select(idx), pt.select(idx), cfg, mode)
        conv = conv | (go_on & (g.abs().amax(1) <= cfg.tolerance_grad))
        # hopeless: damping so large that no step can be taken any more
        done = conv | (lam > 1e12) | (n_it >= max_iter)
    if rows.numel():
        x_out[rows], f_out[rows], it_out[rows], conv_out[rows] = x, e, n_it, conv
    return GNResult(x_out, f_out, it_out, conv_out)


def _tilt(root: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Root tilt x_0 = log(Ry(-heading) R) (B, 3) of root rotations R (B, 3, 3), as
    motionprior.recon.energy.pose_vector computes it, with Ry(-heading) (B, 3, 3), the forward axis
    f = R e_z (B, 3) and f_x^2 + f_z^2 (B,) for `_tilt_jacobian`."""
    f = root[..., :, 2]
    ry = heading_rotation(-torch.atan2(f[..., 0], f[..., 2]))
    n2 = (f[..., 0].square() + f[..., 2].square()).clamp_min(1e-12)
    return so3_log(ry @ root), ry, f, n2


def _tilt_jacobian(phi: Tensor, ry: Tensor, f: Tensor, n2: Tensor, w_root: Tensor) -> Tensor:
    """(B, 3, 3) d x_0 / d theta_root; see `tilt_jacobian`."""
    a = torch.stack([f[..., 2], torch.zeros_like(n2), -f[..., 0]], dim=-1) / n2.unsqueeze(-1)
    dh = torch.cross(f, a, dim=-1)  # (B, 3): d heading / d omega
    proj = torch.eye(3, dtype=f.dtype, device=f.device).repeat(f.shape[0], 1, 1)
    proj[:, 1, :] -= dh  # I - e_y dh^T
    return inverse_right_jacobian(-phi) @ ry @ proj @ w_root  # J_l^-1(phi) = J_r^-1(-phi)


def tilt_jacobian(root: Tensor, w_root: Tensor) -> tuple[Tensor, Tensor]:
    """Root tilt x_0 = log(Ry(-heading) R) of root rotations R (B, 3, 3) and d x_0 / d theta_root.

    w_root: (B, 3, 3) = R J_r(theta_root), the world angular velocity per unit change of the
    root's rotation vector. With f = R e_z the forward axis, heading h = atan2(f_x, f_z) moves by
    dh = (f x a) . omega (a = (f_z, 0, -f_x) / (f_x^2 + f_z^2)), the tilt T = Ry(-h) R turns by
    nu = Ry(-h) (omega - e_y dh) in the world, and log T by J_l^-1(x_0) nu. Returns x_0 (B, 3)
    and the Jacobian (B, 3, 3).
    """
    parts = _tilt(root)
    return parts[0], _tilt_jacobian(*parts, w_root)


def residual_energy(
    energy: FrameEnergy,
    q: Tensor,
    c_pos: Tensor,
    c_rot: Tensor | None,
    weight: Tensor,
    history: Tensor,
    prior: nn.Module | None,
) -> Tensor:
    """(B,) E(q) from the structured pieces (what the solver accepts steps on); equal to the
    FrameEnergy's value to round-off."""
    cfg = energy.r.config
    with torch.no_grad():
        fp = None
        if prior is not None:
            fp = frame_prior(prior, history.to(q.dtype), q.shape[1] - 3)
        p = _Problems(c_pos, c_rot, weight, energy.offsets, fp)
        return _evaluate(energy.model, p, q, cfg).e
