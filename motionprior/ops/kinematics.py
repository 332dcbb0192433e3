"""Batched, differentiable forward kinematics."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from motionprior.data.skeleton import Skeleton


class _Plan:
    """Joints in level order (depth 0, 1, ...): level l is the slice bounds[l]:bounds[l+1] of
    that order; parent_pos[l-1] are the level-order positions of its joints' parents."""

    def __init__(self, skeleton: Skeleton) -> None:
        depths = skeleton.depths()
        parents = np.asarray(skeleton.parents)
        levels = [np.flatnonzero(depths == d) for d in range(int(depths.max()) + 1)]
        order = np.concatenate(levels)
        position = np.argsort(order)  # joint -> its position in level order
        self.bounds = np.cumsum([0] + [len(lv) for lv in levels]).tolist()
        self.order = torch.as_tensor(order)
        self.inverse = torch.as_tensor(position)
        self.parent_pos = [torch.as_tensor(position[parents[lv]]) for lv in levels[1:]]
        # the same parents as positions inside the level above (their depth is one less)
        self.parent_slot = [p - s for p, s in zip(self.parent_pos, self.bounds, strict=False)]

    def to(self, fn: Any) -> _Plan:
        self.order, self.inverse = fn(self.order), fn(self.inverse)
        self.parent_pos = [fn(t) for t in self.parent_pos]
        self.parent_slot = [fn(t) for t in self.parent_slot]
        return self


def _mm(a: torch.Tensor, b: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
    """3x3 products in batch-last layout: a (n, 3, 3, B), b (n, 3, 3, B) -> a_i @ b_i per
    column, as three multiply-adds over contiguous batch vectors (batched matmul of 3x3
    matrices runs ~15x slower: one tiny GEMM per pose)."""
    out = torch.mul(a[:, :, 0:1], b[:, 0:1], out=out)
    out.addcmul_(a[:, :, 1:2], b[:, 1:2])
    return out.addcmul_(a[:, :, 2:3], b[:, 2:3])


def _mv(a: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """a (n, 3, 3, B) times vectors v (n, 3, B or 1) -> (n, 3, B)."""
    return a[:, :, 0] * v[:, None, 0] + a[:, :, 1] * v[:, None, 1] + a[:, :, 2] * v[:, None, 2]


def _small_batch_fk(
    root: torch.Tensor, local: torch.Tensor, offsets: torch.Tensor, plan: _Plan
) -> tuple[torch.Tensor, torch.Tensor]:
    """The same FK for a few poses (a streamed frame): per level one gather and one batched
    matmul under plain autograd -- fewer, larger-per-pose ops than _LevelFK, whose fixed
    cost per level (the layout change, nine multiply-adds) only pays off over many poses."""
    b = plan.bounds
    loc = local.index_select(1, plan.order)
    off = offsets.index_select(-2, plan.order)
    g, p = loc[:, : b[1]], root[:, None].expand(-1, b[1], 3)
    rots, poss = [g], [p]
    for lv, slot in enumerate(plan.parent_slot, start=1):
        s, e = b[lv], b[lv + 1]
        gp = g.index_select(1, slot)
        p = p.index_select(1, slot) + (gp @ off[..., s:e, :, None])[..., 0]
        g = gp @ loc[:, s:e]
        rots.append(g)
        poss.append(p)
    inv = plan.inverse
    return torch.cat(poss, 1).index_select(1, inv), torch.cat(rots, 1).index_select(1, inv)


#: below this many poses a call takes _small_batch_fk (measured crossover on a 2-core Xeon)
SMALL_BATCH = 256


class _LevelFK(torch.autograd.Function):
    """FK on flat batches, computed in level order and batch-last layout ((J, 3, 3, B): every
    elementwise op runs over contiguous vectors of B poses), with the analytic backward: for a
    joint j of parent p, R_j = R_p L_j and P_j = P_p + R_p o_j, so (reverse level order)
    dL_j = R_p^T dR_j, dR_p += dR_j L_j^T + dP_j o_j^T, dP_p += dP_j and do_j = R_p^T dP_j.
    (Autograd through the level loop records every gather and slice write and zero-fills a
    full-size gradient for each.) The layout change is one gather each way."""

    @staticmethod
    def forward(ctx, root, local, offsets, plan):  # noqa: ANN001 - autograd.Function signature
        # root (B, 3), local (B, J, 3, 3), offsets (J, 3) or (B, J, 3), one dtype and device
        b = plan.bounds
        loc = local.permute(1, 2, 3, 0).index_select(0, plan.order)  # (J, 3, 3, B)
        off = offsets[..., None] if offsets.dim() == 2 else offsets.permute(1, 2, 0)
        off = off.index_select(0, plan.order)  # (J, 3, 1 or B)
        rot = torch.empty_like(loc)
        pos = loc.new_empty(loc.shape[0], 3, loc.shape[-1])
        rot[: b[1]] = loc[: b[1]]
        pos[: b[1]] = root.T
        for lv, pp in enumerate(plan.parent_pos, start=1):
            s, e = b[lv], b[lv + 1]
            gp = rot.index_select(0, pp)
            _mm(gp, loc[s:e], out=rot[s:e])
            torch.add(pos.index_select(0, pp), _mv(gp, off[s:e]), out=pos[s:e])
        ctx.plan = plan
        ctx.shared_offsets = offsets.dim() == 2
        ctx.save_for_backward(rot, loc, off)
        inv = plan.inverse
        return pos.permute(2, 0, 1).index_select(1, inv), rot.permute(3, 0, 1, 2).index_select(
            1, inv
        )

    @staticmethod
    def backward(ctx, g_pos, g_rot):  # noqa: ANN001
        plan = ctx.plan
        rot, loc, off = ctx.saved_tensors
        b = plan.bounds
        g_pos = g_pos.permute(1, 2, 0).index_select(0, plan.order)  # (J, 3, B), accumulated
        g_rot = g_rot.permute(1, 2, 3, 0).index_select(0, plan.order)  # (J, 3, 3, B)
        g_loc = torch.empty_like(loc)
        g_off = torch.zeros_like(off) if ctx.needs_input_grad[2] else None
        for lv in range(len(plan.parent_pos), 0, -1):
            s, e, pp = b[lv], b[lv + 1], plan.parent_pos[lv - 1]
            gp_t = rot.index_select(0, pp).transpose(1, 2)
            gr, gx = g_rot[s:e], g_pos[s:e].clone()  # clone: index_add_ refuses a self-view
            _mm(gp_t, gr, out=g_loc[s:e])
            up = _mm(gr, loc[s:e].transpose(1, 2)).addcmul_(gx[:, :, None], off[s:e, None])
            g_rot.index_add_(0, pp, up)
            g_pos.index_add_(0, pp, gx)
            if g_off is not None:
                g = _mv(gp_t, gx)
                g_off[s:e] = g.sum(-1, keepdim=True) if ctx.shared_offsets else g
        g_loc[: b[1]] = g_rot[: b[1]]
        g_root = g_pos[: b[1]].sum(0).T
        inv = plan.inverse
        g_loc = g_loc.permute(3, 0, 1, 2).index_select(1, inv)
        if g_off is not None:
            g_off = g_off.index_select(0, inv)
            g_off = g_off[..., 0] if ctx.shared_offsets else g_off.permute(2, 0, 1)
        return g_root, g_loc, g_off, None


class ForwardKinematics(nn.Module):
    """Global joint positions and rotations from root positions and local rotations.

    forward(root_positions (..., 3), local_rotations (..., J, 3, 3), local_translations=None)
    -> positions (..., J, 3), global_rotations (..., J, 3, 3).

    Any leading batch dims, float32 or float64 (follows the input), any device. Joints are
    processed one tree level at a time (about ten levels for a human), each level three
    multiply-adds over batch-last vectors into a preallocated buffer, so there is no Python loop
    over frames or joints; the backward is analytic (_LevelFK). `local_translations` (..., J, 3)
    replaces the rest offsets where a rig animates them.
    """

    def __init__(self, skeleton: Skeleton):
        super().__init__()
        self.skeleton = skeleton
        self.num_joints = skeleton.num_joints
        self._plan = _Plan(skeleton)
        self.register_buffer("offsets", torch.as_tensor(skeleton.offsets), persistent=False)

    def _apply(self, fn, recurse=True):  # keep the index tensors beside the buffers
        self._plan.to(fn)
        return super()._apply(fn, recurse)

    def forward(
        self,
        root_positions: torch.Tensor,
        local_rotations: torch.Tensor,
        local_translations: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        root_positions = torch.as_tensor(root_positions)
        local_rotations = torch.as_tensor(local_rotations, device=root_positions.device)
        j = self.num_joints
        if local_rotations.shape[-3:] != (j, 3, 3):
            raise ValueError(
                f"local_rotations must be (..., {j}, 3, 3), got {tuple(local_rotations.shape)}"
            )
        dtype, device = local_rotations.dtype, local_rotations.device
        lead = local_rotations.shape[:-3]
        if local_translations is None:
            offsets = self.offsets.to(device=device, dtype=dtype)
        else:
            offsets = torch.as_tensor(local_translations, device=device).to(dtype)
            offsets = offsets.expand(*lead, j, 3).reshape(-1, j, 3)
        root = root_positions.to(dtype).expand(*lead, 3).reshape(-1, 3)
        local = local_rotations.reshape(-1, j, 3, 3)
        if local.shape[0] < SMALL_BATCH:
            pos, rot = _small_batch_fk(root, local, offsets, self._plan)
        else:
            pos, rot = _LevelFK.apply(root, local, offsets, self._plan)
        return pos.reshape(*lead, j, 3), rot.reshape(*lead, j, 3, 3)
