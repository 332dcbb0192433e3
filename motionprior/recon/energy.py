"""The per-frame MAP energy with an analytic gradient through forward kinematics.

Autograd through FK builds a graph of a few hundred tiny operations per evaluation, and for
one frame of one sequence its backward pass costs more than everything else. The structure
gives the gradient directly: E_lik = |rho|^2 / 2 with the marker residuals rho and their
closed-form Jacobian J of `motionprior.recon.marker_terms` (the ones Gauss-Newton uses), so
dE_lik / dq = J^T rho. The prior's part (and the root tilt's, a few operations) still goes
through autograd. `LikelihoodFunction` wraps value and gradient as an autograd Function, so any
L-BFGS (torch's or the batched one) uses it unchanged.

`FrameEnergy` is that energy for one frame of B sequences (what both solvers minimise, and what
Gauss-Newton accepts its steps on); `GroupedPrior` lets one batch mix priors (folds).
"""

from __future__ import annotations

import torch
from torch import nn

from motionprior.data.skeleton import Skeleton
from motionprior.ops.so3 import so3_exp, so3_log, split_heading
from motionprior.recon.marker_terms import MarkerModel


def pose_vector(q: torch.Tensor, root_rotation: torch.Tensor) -> torch.Tensor:
    """(B, D): the root's tilt (heading removed) and the moving joints' rotation vectors."""
    _, tilt = split_heading(root_rotation)
    return torch.cat([so3_log(tilt), q[:, 6:]], dim=1)


class LikelihoodFunction(torch.autograd.Function):
    """E_lik(q) (B,) with its closed-form gradient attached (see the module docstring).

    The prior term is added outside, in ordinary autograd: it is a few operations on the pose
    vector, and one backward pass of the solver then covers both terms.
    """

    @staticmethod
    def forward(ctx, q, model, c_pos, c_rot, weight, sigma_p, sigma_r, use_rot, offsets):
        e, grad, _ = model.energy_and_grad(
            q.detach(), c_pos, c_rot, weight, sigma_p, sigma_r, use_rot, offsets
        )
        ctx.save_for_backward(grad)
        return e

    @staticmethod
    def backward(ctx, grad_e):
        (grad,) = ctx.saved_tensors
        return (grad_e.unsqueeze(-1) * grad, None, None, None, None, None, None, None, None)


class FrameEnergy(nn.Module):
    """E_lik + E_prior for one frame of B sequences: (B, n_q) unknowns -> (B,) energies.

    reconstructor: a Reconstructor (its config, dtype, device, featurizer, fk, marker_layer).
    gradient="analytic" (default) attaches the closed-form gradient of motionprior.recon.energy;
    "autograd" differentiates the same energy through FK (the reference it is tested against).
    """

    def __init__(self, reconstructor, skeletons: list[Skeleton]):
        super().__init__()
        r = reconstructor
        self.r = r
        dt = r.dtype
        offsets = torch.stack([torch.as_tensor(s.offsets, dtype=dt) for s in skeletons])
        self.offsets = offsets.to(r.device)  # (B, J, 3): bone lengths differ per subject
        self.moving = torch.as_tensor(r.featurizer.moving, device=r.device)
        self.fixed = torch.as_tensor(r.featurizer.fixed, dtype=dt, device=r.device)
        self.model = MarkerModel(r.fk, r.marker_layer, self.offsets, self.moving, self.fixed)

    def rotations(self, q: torch.Tensor) -> torch.Tensor:
        """(B, n_q) -> local rotations (B, J, 3, 3)."""
        return self.model.rotations(q)

    def pose(self, q: torch.Tensor, local: torch.Tensor) -> torch.Tensor:
        """(B, D) pose vectors: root tilt (heading removed) and the moving joints' rotvecs."""
        return pose_vector(q, local[:, 0])

    def forward(
        self,
        q: torch.Tensor,
        c_pos: torch.Tensor,
        c_rot: torch.Tensor | None,
        weight: torch.Tensor,
        history: torch.Tensor,
        prior: nn.Module | None,
        rows: torch.Tensor | None = None,
        target: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(B, n_q) or, with `rows` (R,), the (R, n_q) unknowns of those sequences -> energies.

        target (B, n_q) or None: the predicted pose; with config.smooth_weight w > 0 the energy
        has w / 2 |q_joints - target_joints|^2 (the joints' rotation vectors) added.
        """
        cfg = self.r.config
        smooth = 0.0
        if target is not None and cfg.smooth_weight > 0:
            tj = target[:, 6:] if rows is None else target[rows, 6:]
            smooth = 0.5 * cfg.smooth_weight * (q[:, 6:] - tj).square().sum(1)
        offsets = self.offsets
        if rows is not None:
            c_pos, weight, history, offsets = (
                c_pos[rows],
                weight[rows],
                history[rows],
                offsets[rows],
            )
            c_rot = None if c_rot is None else c_rot[rows]
        if cfg.gradient == "analytic":
            e = LikelihoodFunction.apply(
                q,
                self.model,
                c_pos,
                c_rot,
                weight,
                cfg.sigma_p,
                cfg.sigma_r,
                cfg.use_orientation,
                offsets,
            )
            if prior is not None:
                x = pose_vector(q, so3_exp(q[:, 3:6]))
                e = e - cfg.prior_weight * _log_prob(prior, torch.cat([x, history], dim=1), rows)
            return e + smooth
        local = self.rotations(q)
        pos, rot = self.r.fk(q[:, :3], local, offsets)
        mp, mr = self.r.marker_layer(pos, rot)
        e = (weight * (mp - c_pos).square().sum(-1)).sum(-1) / (2 * cfg.sigma_p**2)
        if c_rot is not None and cfg.use_orientation:
            dev = so3_log(c_rot.transpose(-1, -2) @ mr)
            e = e + (weight * dev.square().sum(-1)).sum(-1) / (2 * cfg.sigma_r**2)
        if prior is not None:
            window = torch.cat([self.pose(q, local), history], dim=1)
            e = e - cfg.prior_weight * _log_prob(prior, window, rows)
        return e + smooth


class GroupedPrior(nn.Module):
    """Several priors over the same windows, one per group of rows (e.g. one per fold).

    groups: (B,) group of each sequence. log_prob(X (R, D), rows (R,) or None) evaluates every
    row with its own group's prior: one call per group present, so a batch can mix folds.
    """

    def __init__(self, priors: list[nn.Module], groups: torch.Tensor):
        super().__init__()
        self.group_priors = priors
        self.groups = groups

    def log_prob(self, X: torch.Tensor, rows: torch.Tensor | None = None) -> torch.Tensor:
        if len(self.group_priors) == 1:
            return self.group_priors[0].log_prob(X)
        g = self.groups if rows is None else self.groups[rows]
        parts, order = [], []
        for gid in torch.unique(g).tolist():
            idx = (g == gid).nonzero().squeeze(1)
            parts.append(self.group_priors[gid].log_prob(X[idx]))
            order.append(idx)
        return torch.cat(parts)[torch.argsort(torch.cat(order))]  # back to row order


def _log_prob(prior: nn.Module, window: torch.Tensor, rows: torch.Tensor | None) -> torch.Tensor:
    if isinstance(prior, GroupedPrior):
        return prior.log_prob(window, rows)
    return prior.log_prob(window)
