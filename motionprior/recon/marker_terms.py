"""The marker term of the per-frame energy, defined once for both solvers: residuals, their
Jacobian, and the second-order part of the positions' Hessian.

rho(q) = [sqrt(w) (p_m - c_m) / sigma_p, sqrt(w) log(R_c,m^T R_m) / sigma_r], E_lik = |rho|^2 / 2.
Perturbing joint a's rotation vector by d turns everything below it by the world angular vector
W_a d (W_a = G_a J_r(theta_a), G_a its global rotation), so d p_m / d theta_a = -[p_m - p_a]_x
W_a and d r_m / d theta_a = J_r^-1(r_m) R_m^T W_a for the joints a at or above marker m's joint,
and d p_m / d root = I. `MarkerModel.residuals` / `jacobian` build rho and its Jacobian with a
few batched products per problem (no loop over markers or joints); L-BFGS takes E_lik and its
gradient J^T rho (`energy_and_grad`), Gauss-Newton the Jacobian itself.

Large residuals: where the markers and the prior disagree, the part of the position term's
Hessian that Gauss-Newton drops, sum_m lambda_m . d^2 p_m, is as large as the curvature the
prior gives the directions the markers barely see (e.g. neck against head). `position_hessian`
computes it exactly (closed form, tested against autograd), so GN's steps are Newton steps for
the marker positions.

Forward kinematics here runs one tree level at a time on 4x4 transforms (one gather and one
product per level) over the joints in level order, so an evaluation is a few dozen tensor ops.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from motionprior.ops.so3 import (
    exp_and_right_jacobian,
    inverse_right_jacobian,
    left_jacobian_transpose_derivative,
    skew,
    so3_exp,
    so3_log,
)


@dataclass
class MarkerResiduals:
    """Whitened marker residuals of B problems (and what their Jacobian needs).

    res: (B, R) with R = 3 M (positions) [+ 3 M (orientations)], so E_lik = |res|^2 / 2.
    jac: (B, R, n_q) d res / d q, or None until `MarkerModel.jacobian` fills it.
    rots: (B, n_rot, 3, 3) local rotations of the joints in q (Exp of their rotvecs); w: (B,
    n_rot, 3, 3) their W_a; p_q: (B, n_rot, 3) their positions; g_q: (B, n_rot, 3, 3) their
    global rotations; mp, mr: (B, M, 3), (B, M, 3, 3) markers; dev: (B, M, 3) orientation
    deviations log(R_c^T R_m) or None; sw: (B, M, 1) sqrt(weight); c_pos: (B, M, 3) targets.
    """

    res: Tensor
    jac: Tensor | None
    rots: Tensor
    w: Tensor
    p_q: Tensor
    g_q: Tensor
    mp: Tensor
    mr: Tensor
    dev: Tensor | None
    sw: Tensor
    c_pos: Tensor


class MarkerModel:
    """FK + markers of B sequences, and the marker term's residuals and derivatives.

    fk: ForwardKinematics of the canonical body (its skeleton); marker_layer: its MarkerLayer
    (read at every call: calibration moves its offsets). offsets: (B, J, 3) per-sequence bone
    offsets. moving: joints in q (after the root). fixed: (J, 3, 3) rotations of the joints not
    in q.
    """

    def __init__(self, fk, marker_layer, offsets: Tensor, moving: Tensor, fixed: Tensor):
        self.fk, self.markers = fk, marker_layer
        self.offsets = offsets
        self.moving = moving
        self.index = torch.cat([moving.new_zeros(1), moving])  # joints with a rotvec in q
        self.fixed = fixed
        dt, dev = fixed.dtype, fixed.device
        skel = fk.skeleton
        parents = np.asarray(skel.parents)
        J = fixed.shape[0]
        index = self.index.cpu().numpy()
        marker_joints = marker_layer.joints.cpu().numpy()
        # below[m, a]: joint a of q is the marker's joint or one of its ancestors
        below = np.zeros((len(marker_joints), J))
        for m, j in enumerate(marker_joints.tolist()):
            while j >= 0:
                below[m, j] = 1.0
                j = parents[j]
        self.below = torch.as_tensor(below[:, index], dtype=dt, device=dev)  # (M, n_rot)
        # anc: 1 in the 3x3 block (a, b) where joint b of q is a strict ancestor of joint a
        slot = {j: i for i, j in enumerate(index.tolist())}
        anc = np.zeros((len(index), len(index)))
        for a, j in enumerate(index.tolist()):
            j = parents[j]
            while j >= 0:
                if j in slot:
                    anc[a, slot[j]] = 1.0
                j = parents[j]
        anc = np.repeat(np.repeat(anc, 3, 0), 3, 1)
        self.ancestors = torch.as_tensor(anc, dtype=dt, device=dev)
        self.tree_order = bool((index[1:] > index[:-1]).all())  # parents before children in q
        # FK in level order: joint order[i] is the i-th; levels are contiguous ranges of it
        depths = skel.depths()
        levels = [np.flatnonzero(depths == d) for d in range(int(depths.max()) + 1)]
        order = np.concatenate(levels)
        pos_of = np.argsort(order)  # joint -> its place in level order
        self._order = torch.as_tensor(order, device=dev)
        self._bounds = np.cumsum([0] + [len(lv) for lv in levels]).tolist()
        # each level's parents, as places inside the previous level's block
        self._parent_slots = [
            torch.as_tensor(pos_of[parents[lv]] - self._bounds[i], device=dev)
            for i, lv in enumerate(levels[1:])
        ]
        self._fixed_lv = fixed[self._order].contiguous()
        self._q_lv = torch.as_tensor(pos_of[index], device=dev)  # joints of q, level order
        self._m_lv = torch.as_tensor(pos_of[marker_joints], device=dev)
        self._bottom = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=dt, device=dev)

    # -- forward kinematics --------------------------------------------------------------------
    def rotations(self, q: Tensor) -> Tensor:
        """(B, n_q) -> local rotations (B, J, 3, 3)."""
        return self.local_rotations(so3_exp(q[:, 3:].reshape(q.shape[0], -1, 3)))

    def local_rotations(self, rots: Tensor) -> Tensor:
        """(B, n_rot, 3, 3) rotations of the joints in q -> all local rotations (B, J, 3, 3)."""
        B = rots.shape[0]
        return self.fixed.expand(B, *self.fixed.shape).index_copy(1, self.index, rots)

    def _transforms(self, root: Tensor, rots: Tensor, offsets: Tensor) -> Tensor:
        """(B, J, 4, 4) global transforms in level order (`_order`) from root positions (B, 3),
        the rotations of the joints in q (B, n_rot, 3, 3) and bone offsets (B, J, 3)."""
        B = rots.shape[0]
        local = self._fixed_lv.expand(B, -1, -1, -1).index_copy(1, self._q_lv, rots)
        trans = torch.cat([root[:, None], offsets[:, self._order[1:]]], dim=1)  # root first
        top = torch.cat([local, trans[..., None]], dim=-1)  # (B, J, 3, 4)
        t = torch.cat([top, self._bottom.expand(B, top.shape[1], 1, 4)], dim=-2)
        b = self._bounds
        g = t[:, : b[1]]
        out = [g]
        for i, ps in enumerate(self._parent_slots):
            g = g[:, ps] @ t[:, b[i + 1] : b[i + 2]]
            out.append(g)
        return torch.cat(out, dim=1)

    # -- residuals and derivatives -------------------------------------------------------------
    def residuals(
        self,
        q: Tensor,
        c_pos: Tensor,
        c_rot: Tensor | None,
        weight: Tensor,
        sigma_p: float,
        sigma_r: float,
        use_rot: bool,
        offsets: Tensor | None = None,
        jacobian: bool = True,
    ) -> MarkerResiduals:
        """Residuals sqrt(w) (p_m - c_m) / sigma_p, sqrt(w) log(R_c^T R_m) / sigma_r [and d / dq].

        q: (B, n_q); c_pos: (B, M, 3); c_rot: (B, M, 3, 3) or None; weight: (B, M);
        offsets: (B, J, 3) bone offsets of these B problems (default: the model's). One FK pass.
        """
        B = q.shape[0]
        rots, jr = exp_and_right_jacobian(q[:, 3:].reshape(B, -1, 3))
        g = self._transforms(q[:, :3], rots, self.offsets if offsets is None else offsets)
        gm = g[:, self._m_lv]  # (B, M, 4, 4)
        mr = gm[..., :3, :3]
        off = self.markers.offsets.to(q.dtype)
        mp = gm[..., :3, 3] + (mr @ off[..., None])[..., 0]
        gq = g[:, self._q_lv]
        sw = weight.sqrt().unsqueeze(-1)  # (B, M, 1)
        rp = sw * (mp - c_pos) / sigma_p
        dev = None
        if use_rot and c_rot is not None:
            dev = so3_log(c_rot.transpose(-1, -2) @ mr)
            res = torch.cat([rp.flatten(1), (sw * dev / sigma_r).flatten(1)], dim=1)
        else:
            res = rp.flatten(1)
        g_q = gq[..., :3, :3]
        out = MarkerResiduals(
            res, None, rots, g_q @ jr, gq[..., :3, 3], g_q, mp, mr, dev, sw, c_pos
        )
        if jacobian:
            out.jac = self.jacobian(out, sigma_p, sigma_r)
        return out

    def jacobian(self, s: MarkerResiduals, sigma_p: float, sigma_r: float) -> Tensor:
        """(B, R, n_q) d res / d q from the FK state of `residuals`.

        Position rows: root translation I; joint a: -[p_m - p_a]_x W_a = -[p_m]_x W_a +
        [p_a]_x W_a, i.e. one (3M x 3) @ (3 x 3 n_rot) product per problem plus a term shared by
        all markers. Orientation rows: J_r^-1(dev_m) R_m^T W_a, one (3M x 3) @ (3 x 3 n_rot)
        product. Both are masked by which joints lie at or above the marker's joint (and by
        sqrt(weight)).
        """
        B, M = s.mp.shape[:2]
        w, n_rot = s.w, s.w.shape[1]
        w_cat = w.transpose(1, 2).reshape(B, 3, 3 * n_rot)  # [W_0 W_1 ...] side by side
        below = self.below[None, :, None, :, None]  # (1, M, 1, n_rot, 1)
        jp = skew(s.mp).reshape(B, 3 * M, 3) @ w_cat  # (B, 3M, 3 n_rot): [p_m]_x W_a
        pw = (skew(s.p_q) @ w).transpose(1, 2).reshape(B, 1, 3, 3 * n_rot)
        jp = (pw - jp.view(B, M, 3, 3 * n_rot)).view(B, M, 3, n_rot, 3)
        jp = jp * (below * (s.sw / sigma_p)[..., None, None])
        eye = torch.eye(3, dtype=w.dtype, device=w.device) / sigma_p
        root = (s.sw[..., None] * eye).expand(B, M, 3, 3)
        pos_rows = torch.cat([root, jp.reshape(B, M, 3, 3 * n_rot)], dim=-1).view(B, 3 * M, -1)
        if s.dev is None:
            return pos_rows
        # R_c^T R_m' = (R_c^T R_m) Exp(R_m^T omega), so d dev = J_r^-1(dev) R_m^T omega
        lhs = inverse_right_jacobian(s.dev) @ s.mr.transpose(-1, -2)  # (B, M, 3, 3)
        jr = (lhs.reshape(B, 3 * M, 3) @ w_cat).view(B, M, 3, n_rot, 3)
        jr = jr * (below * (s.sw / sigma_r)[..., None, None])
        rot_rows = torch.cat([torch.zeros_like(root), jr.reshape(B, M, 3, 3 * n_rot)], dim=-1)
        return torch.cat([pos_rows, rot_rows.view(B, 3 * M, -1)], dim=1)

    def position_hessian(
        self,
        q: Tensor,
        s: MarkerResiduals,
        weight: Tensor,
        sigma_p: float,
        lower: bool = False,
    ) -> Tensor:
        """(B, n_q - 3, n_q - 3) the second-order part sum_m lambda_m . d^2 p_m / dq^2 of the
        position term's Hessian (lambda_m = w_m (p_m - c_m) / sigma_p^2), which Gauss-Newton
        drops, over the rotation vectors of q (it is 0 in the root position). lower=True: only
        the lower triangle is right (what a Cholesky factorisation reads), when the joints of q
        are in tree order (parents first), which saves a pass.

        With Q_a = sum_{m below a} [r_ma]_x [lambda_m]_x (r_ma = p_m - p_a) and W the joints'
        angular Jacobians: block (a, b) is W_a^T Q_a W_b when b is a strict ancestor of a
        (rotating b turns a's whole subtree), its transpose the other way round, 0 for joints on
        different branches, and W_a^T Q_a^T W_a + d(J_l(theta_a)^T v_a) / d theta_a on the
        diagonal (v_a = G_parent^T tau_a, the torque of a's markers in the parent frame).
        """
        B, M = s.mp.shape[:2]
        w, n_rot = s.w, s.w.shape[1]
        theta = q[:, 3:].reshape(B, n_rot, 3)
        lam = weight[..., None] * (s.mp - s.c_pos) / sigma_p**2  # (B, M, 3)
        bt = self.below.T  # (n_rot, M)
        p_a = s.p_q  # (B, n_rot, 3)
        # Q_a = sum_m below (lambda_m r_ma^T - (r_ma . lambda_m) I)
        lam_a = bt @ lam  # (B, n_rot, 3)
        lp = (bt @ (lam[..., :, None] * s.mp[..., None, :]).view(B, M, 9)).view(B, n_rot, 3, 3)
        q_a = lp - lam_a[..., :, None] * p_a[..., None, :]
        tr = torch.diagonal(q_a, dim1=-2, dim2=-1).sum(-1)
        q_a = q_a - tr[..., None, None] * torch.eye(3, dtype=lam.dtype, device=lam.device)
        wt = w.transpose(-1, -2)
        wq = wt @ q_a  # (B, n_rot, 3, 3)
        # every block W_a^T Q_a W_b in one product, kept where b is a strict ancestor of a
        w_cat = w.transpose(1, 2).reshape(B, 3, 3 * n_rot)  # [W_0 W_1 ...]
        h = (wq.reshape(B, 3 * n_rot, 3) @ w_cat) * self.ancestors
        if not (lower and self.tree_order):  # (joints of q not in tree order) the other triangle
            h = h + h.transpose(1, 2)
        # torque of the markers below a (positions only), in a's parent frame
        tau = bt @ torch.cross(s.mp, lam, dim=-1) - torch.cross(p_a, lam_a, dim=-1)
        v = (s.rots @ (s.g_q.transpose(-1, -2) @ tau[..., None]))[..., 0]
        diag = wt @ q_a.transpose(-1, -2) @ w + left_jacobian_transpose_derivative(theta, v)
        blocks = h.view(B, n_rot, 3, n_rot, 3).diagonal(dim1=1, dim2=3)  # (B, 3, 3, n_rot) view
        blocks += diag.permute(0, 2, 3, 1)
        return h

    def energy_and_grad(self, q, c_pos, c_rot, weight, sigma_p, sigma_r, use_rot, offsets=None):
        """E_lik (B,) and dE_lik/dq = J^T rho (B, n_q), plus the local rotations (B, J, 3, 3).

        offsets: (B, J, 3) bone offsets of these rows (default: all sequences' offsets)."""
        s = self.residuals(q, c_pos, c_rot, weight, sigma_p, sigma_r, use_rot, offsets)
        e = 0.5 * s.res.square().sum(1)
        grad = (s.res[:, None, :] @ s.jac)[:, 0]
        return e, grad, self.local_rotations(s.rots)
