"""The per-frame MAP energy with an analytic gradient through forward kinematics.

Autograd through FK builds a graph of a few hundred tiny operations per evaluation, and for
one frame of one sequence its backward pass costs more than everything else. The structure
gives the gradient directly: perturbing joint a's rotation vector by d turns everything below
it by the world angular vector w = W_a d, with W_a = G_a J_r(theta_a) (G_a its global
rotation, J_r the right Jacobian of SO(3)). So, with g_m = w_m (p_m - c_m) / sigma_p^2 and
h_m = w_m R_m log(R_c,m^T R_m) / sigma_r^2 for marker m,

    dE_lik / d theta_a = W_a^T sum_{m below a} [ (p_m - p_a) x g_m + h_m ]
    dE_lik / d root    = sum_m g_m

(the orientation term needs no inverse Jacobian because J_r^-T(r) r = r). The prior's part
(and the root tilt's, a few operations) still goes through autograd. `LikelihoodFunction`
wraps value and gradient as an autograd Function, so any L-BFGS (torch's or the batched one)
uses it unchanged.
"""

from __future__ import annotations

import numpy as np
import roma
import torch

from motionprior.ops.so3 import so3_log, split_heading


def skew(v: torch.Tensor) -> torch.Tensor:
    """(..., 3) -> (..., 3, 3) cross-product matrices."""
    z = torch.zeros_like(v[..., 0])
    x, y, w = v.unbind(-1)
    return torch.stack([z, -w, y, w, z, -x, -y, x, z], dim=-1).reshape(*v.shape, 3)


def right_jacobian(theta: torch.Tensor) -> torch.Tensor:
    """(..., 3) rotation vectors -> (..., 3, 3) right Jacobians: Exp(t + d) ~ Exp(t) Exp(J_r d)."""
    t2 = (theta * theta).sum(-1, keepdim=True).unsqueeze(-1)
    small = t2 < 1e-10
    t2s = torch.where(small, torch.ones_like(t2), t2)
    t = t2s.sqrt()
    a = torch.where(small, 0.5 - t2 / 24.0, (1 - torch.cos(t)) / t2s)
    b = torch.where(small, 1.0 / 6.0 - t2 / 120.0, (t - torch.sin(t)) / (t2s * t))
    k = skew(theta)
    return torch.eye(3, dtype=theta.dtype, device=theta.device) - a * k + b * (k @ k)


class MarkerModel:
    """FK + markers of B sequences and the analytic gradient of the marker term.

    fk: ForwardKinematics of the canonical body; marker_layer: its MarkerLayer.
    offsets: (B, J, 3) per-sequence bone offsets. moving: joints in q (after the root).
    fixed: (J, 3, 3) rotations of the joints not in q.
    """

    def __init__(self, fk, marker_layer, offsets, moving, fixed):
        self.fk, self.markers = fk, marker_layer
        self.offsets = offsets
        self.moving = moving
        self.index = torch.cat([moving.new_zeros(1), moving])  # joints with a rotvec in q
        self.fixed = fixed
        J = fixed.shape[0]
        parents = fk.skeleton.parents
        # below[m, j]: joint j is the marker's joint or one of its ancestors
        below = np.zeros((len(marker_layer.joints), J))
        for m, j in enumerate(marker_layer.joints.tolist()):
            while j >= 0:
                below[m, j] = 1.0
                j = parents[j]
        self.below = torch.as_tensor(
            below[:, self.index.cpu().numpy()], dtype=fixed.dtype, device=fixed.device
        )

    def rotations(self, q: torch.Tensor) -> torch.Tensor:
        """(B, n_q) -> local rotations (B, J, 3, 3)."""
        B = q.shape[0]
        rots = roma.rotvec_to_rotmat(q[:, 3:].reshape(B, -1, 3))
        return self.fixed.expand(B, *self.fixed.shape).index_copy(1, self.index, rots)

    def energy_and_grad(self, q, c_pos, c_rot, weight, sigma_p, sigma_r, use_rot, offsets=None):
        """E_lik (B,) and dE_lik/dq (B, n_q), plus the local rotations (for the pose vector).

        offsets: (B, J, 3) bone offsets of these rows (default: all sequences' offsets)."""
        B = q.shape[0]
        local = self.rotations(q)
        pos, glob = self.fk(q[:, :3], local, self.offsets if offsets is None else offsets)
        mp, mr = self.markers(pos, glob)  # (B, M, 3), (B, M, 3, 3)
        diff = mp - c_pos
        w = weight.unsqueeze(-1)
        e = 0.5 * (weight * diff.square().sum(-1)).sum(-1) / sigma_p**2
        g = w * diff / sigma_p**2  # (B, M, 3) dE/dp_m
        torque = torch.cross(mp, g, dim=-1)  # sum over markers of p_m x g_m, later per joint
        if use_rot and c_rot is not None:
            r = so3_log(c_rot.transpose(-1, -2) @ mr)
            e = e + 0.5 * (weight * r.square().sum(-1)).sum(-1) / sigma_r**2
            torque = torque + w * (mr @ r.unsqueeze(-1)).squeeze(-1) / sigma_r**2
        # per joint with a rotvec: tau_a = sum_{m below a} (p_m x g_m + h_m) - p_a x sum g_m
        bt = self.below.T  # (n_rot, M)
        tau = bt @ torque - torch.cross(pos[:, self.index], bt @ g, dim=-1)
        W = glob[:, self.index] @ right_jacobian(q[:, 3:].reshape(B, -1, 3))  # (B, n_rot, 3, 3)
        grad_rot = (W.transpose(-1, -2) @ tau.unsqueeze(-1)).squeeze(-1)
        grad = torch.cat([g.sum(1), grad_rot.reshape(B, -1)], dim=1)
        return e, grad, local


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
