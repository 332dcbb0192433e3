"""Batched Gauss-Newton / Levenberg-Marquardt for the per-frame MAP problem (`recon=gn`).

The per-frame energy of `motionprior.recon.energy.FrameEnergy`,

    E(q) = 1/2 |rho(q)|^2 + lambda_p E_prior(x(q)),

has a least-squares marker term (rho, its Jacobian J and the positions' second-order Hessian
part H_pos: `motionprior.recon.marker_terms`) and a Gaussian-mixture prior over the window
[x_t, h], h = the previous poses (fixed), whose conditional given h is a mixture with exact
gradient and a positive definite GN matrix (`motionprior.priors.conditionals`). x = [log(tilt(
R_root)), joint rotvecs]; the tilt block's derivative is a closed-form 3x3 matrix
(`motionprior.ops.so3.root_tilt_jacobian`).

Each iteration solves (H + lambda diag H_GN) delta = -g, H = J^T J + H_pos + lambda_p S^T H_x S
and g = J^T rho + lambda_p S^T grad_x (S = dx/dq), for every problem with one batched Cholesky
(Newton's matrix where it is positive definite once damped, else the GN matrix; without a prior
H_pos is not used, since unobserved directions would then drift), and accepts the step only
where the true energy E decreases (FrameEnergy's value to round-off; tested). The trial point
is `recon.rotations.retract(q, delta)`: positions add, a rotation block moves multiplicatively
(R <- Exp(v) Exp(J_r(v) d), the same move to first order) where its step is large or would
cross the rotation-vector wrap, and every rotation vector is re-expressed within |v| <= pi, so
the prior always sees the canonical vector of the rotation. Each problem has
its own damping (Nielsen's gain-ratio rule) and stops on its own: when an accepted step gained
less than tolerance_change nats, or (mildly damped) its gain matched the model's prediction to
within tolerance_change (it reached the model's minimum, so what is left is of the order of the
mismatch, and no new linearisation is needed), or the model predicts less than
tolerance_change (that step still evaluated on E and kept only if E fell), or max |dE/dq|
falls under tolerance_grad, or the budget `max_iter` is spent.
Only the problems still running are evaluated (and linearised). The returned energy is never
above the starting one.

Small problems (one frame of a few sequences) run on one thread (`small_problem_threads`):
tensor ops of a few hundred values gain nothing from a second thread and lose much when it is
descheduled by another process.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from motionprior.ops.so3 import root_tilt, root_tilt_jacobian
from motionprior.priors.conditionals import FramePrior, frame_prior, prior_curvature, prior_energy
from motionprior.recon.config import ReconConfig
from motionprior.recon.energy import FrameEnergy
from motionprior.recon.marker_terms import MarkerModel, MarkerResiduals
from motionprior.recon.rotations import retract

__all__ = ["GNResult", "residual_energy", "small_problem_threads", "solve_frame"]

#: a step that moves no coordinate of q by this much (radians, metres) is numerically nothing
_STEP_TOL = 1e-7
#: the step's gain matching the model's prediction only means the model's minimum is reached
#: if the damping is mild: the "matched" stop needs lambda under this
_MATCH_LAM = 1e-3
#: problems of fewer unknowns than this (all B together) run on one thread
_SMALL_PROBLEM = 20_000


@contextlib.contextmanager
def small_problem_threads(n_unknowns: int) -> Iterator[None]:
    """One intra-op thread while solving fewer than _SMALL_PROBLEM unknowns, then restore."""
    threads = torch.get_num_threads()
    if n_unknowns >= _SMALL_PROBLEM or threads == 1:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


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
    target: Tensor | None = None  # (B, n_q - 6) joint rotation vectors the smoothing pulls to

    def select(self, rows: Tensor) -> _Problems:
        return _Problems(
            self.c_pos[rows],
            None if self.c_rot is None else self.c_rot[rows],
            self.weight[rows],
            self.offsets[rows],
            None if self.prior is None else self.prior.select(rows),
            None if self.target is None else self.target[rows],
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
    m = model.residuals(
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
        pt.tilt = root_tilt(m.rots[:, 0])
        x = torch.cat([pt.tilt[0], q[:, 6:]], dim=1)
        pt.prior = prior_energy(p.prior, x)
        pt.e = pt.e + cfg.prior_weight * pt.prior[0]
    if p.target is not None:
        pt.e = pt.e + 0.5 * cfg.smooth_weight * (q[:, 6:] - p.target).square().sum(1)
    return pt


def _curvature(
    model: MarkerModel, p: _Problems, pt: _Point, cfg: ReconConfig, mode: str
) -> tuple[Tensor, Tensor, Tensor]:
    """Gradient g (B, n_q), GN matrix H (B, n_q, n_q) and the second-order part of the marker
    positions' Hessian (B, n_q, n_q) (`MarkerModel.position_hessian`) at an evaluated point."""
    m = pt.markers
    # with a prior every direction has curvature; without one (IK) the markers leave some
    # unobserved, where the second-order part (indefinite, tiny) would only push the pose
    # along directions the energy does not see, frame after frame: plain GN there
    B, n = pt.q.shape
    if p.prior is not None:  # (only its lower triangle: the Cholesky factorisation's part)
        h2 = model.position_hessian(pt.q, m, p.weight, cfg.sigma_p, lower=True)
    else:
        h2 = pt.q.new_zeros(B, n - 3, n - 3)
    jac = model.jacobian(m, cfg.sigma_p, cfg.sigma_r)
    jt = jac.transpose(1, 2)
    g = (jt @ m.res[..., None])[..., 0]
    h = jt @ jac
    if p.prior is not None:
        a = root_tilt_jacobian(*pt.tilt, m.w[:, 0])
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
    if p.target is not None:  # the smoothing term: w/2 |q_joints - target|^2
        g[:, 6:] += cfg.smooth_weight * (pt.q[:, 6:] - p.target)
        h[:, 6:, 6:].diagonal(dim1=1, dim2=2).add_(cfg.smooth_weight)
    return g, h, h2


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
    target: Tensor | None = None,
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
    target: (B, n_q) or None, the predicted pose the smoothing term smooth_weight / 2 |q_j -
    target_j|^2 over the joints' rotation vectors pulls towards (FrameEnergy's `target`).
    Returns a GNResult: x (B, n_q), f (B,) = E(x) <= E(q), n_iter (B,), converged (B,).
    """
    with small_problem_threads(q.numel()), torch.inference_mode():
        res = _solve(energy, q, c_pos, c_rot, weight, history, prior, cfg, max_iter, mode, target)
    # (normal tensors again, which autograd code downstream may use)
    return GNResult(*(t.clone() for t in (res.x, res.f, res.n_iter, res.converged)))


def _solve(
    energy: FrameEnergy,
    q: Tensor,
    c_pos: Tensor,
    c_rot: Tensor | None,
    weight: Tensor,
    history: Tensor,
    prior: nn.Module | None,
    cfg: ReconConfig,
    max_iter: int,
    mode: str,
    target: Tensor | None = None,
) -> GNResult:
    """solve_frame's loop (in inference mode, on the threads it chose)."""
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
    smooth = target is not None and cfg.smooth_weight > 0
    full = _Problems(c_pos, c_rot, weight, energy.offsets, fp, target[:, 6:] if smooth else None)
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
        # (it still stops on the true energy: the step is evaluated and kept only if E fell)
        stall = ok & (pred < ftol) & (lam < 1.0)
        # rotations move on SO(3): large steps multiplicatively, re-expressed within |v| <= pi
        pt = _evaluate(model, p, retract(x, step), cfg)
        n_it += 1
        better = ok & torch.isfinite(pt.e) & (pt.e < e)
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


def residual_energy(
    energy: FrameEnergy,
    q: Tensor,
    c_pos: Tensor,
    c_rot: Tensor | None,
    weight: Tensor,
    history: Tensor,
    prior: nn.Module | None,
    target: Tensor | None = None,
) -> Tensor:
    """(B,) E(q) from the structured pieces (what the solver accepts steps on); equal to the
    FrameEnergy's value to round-off."""
    cfg = energy.r.config
    with torch.no_grad():
        fp = None
        if prior is not None:
            fp = frame_prior(prior, history.to(q.dtype), q.shape[1] - 3)
        smooth = target is not None and cfg.smooth_weight > 0
        p = _Problems(c_pos, c_rot, weight, energy.offsets, fp, target[:, 6:] if smooth else None)
        return _evaluate(energy.model, p, q, cfg).e
