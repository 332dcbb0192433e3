"""Batched, differentiable forward kinematics."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from motionprior.data.skeleton import Skeleton


class ForwardKinematics(nn.Module):
    """Global joint positions and rotations from root positions and local rotations.

    forward(root_positions (..., 3), local_rotations (..., J, 3, 3), local_translations=None)
    -> positions (..., J, 3), global_rotations (..., J, 3, 3).

    Any leading batch dims, float32 or float64 (follows the input), any device. Joints are
    processed one tree level at a time (about ten levels for a human), each level one batched
    product, so there is no Python loop over frames or joints.
    `local_translations` (..., J, 3) replaces the rest offsets where a rig animates them.
    """

    def __init__(self, skeleton: Skeleton):
        super().__init__()
        self.skeleton = skeleton
        depths = skeleton.depths()
        parents = np.asarray(skeleton.parents)
        self.num_joints = skeleton.num_joints
        levels = [np.flatnonzero(depths == d) for d in range(int(depths.max()) + 1)]
        # position of each joint inside its level's tensor, to find parents in the level above
        slot = np.zeros(self.num_joints, dtype=np.int64)
        for lv in levels:
            slot[lv] = np.arange(len(lv))
        self._levels = [torch.as_tensor(lv) for lv in levels]
        self._parent_slots = [torch.as_tensor(slot[parents[lv]]) for lv in levels[1:]]
        order = np.concatenate(levels)
        self._inverse = torch.as_tensor(np.argsort(order))
        self.register_buffer("offsets", torch.as_tensor(skeleton.offsets), persistent=False)

    def _apply(self, fn, recurse=True):  # keep the index tensors beside the buffers
        self._levels = [fn(t) for t in self._levels]
        self._parent_slots = [fn(t) for t in self._parent_slots]
        self._inverse = fn(self._inverse)
        return super()._apply(fn, recurse)

    def forward(
        self,
        root_positions: torch.Tensor,
        local_rotations: torch.Tensor,
        local_translations: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        root_positions = torch.as_tensor(root_positions)
        local_rotations = torch.as_tensor(local_rotations, device=root_positions.device)
        if local_rotations.shape[-3:] != (self.num_joints, 3, 3):
            raise ValueError(
                f"local_rotations must be (..., {self.num_joints}, 3, 3), "
                f"got {tuple(local_rotations.shape)}"
            )
        dtype = local_rotations.dtype
        if local_translations is None:
            offsets = self.offsets.to(device=local_rotations.device, dtype=dtype)
        else:
            offsets = torch.as_tensor(local_translations, device=local_rotations.device).to(dtype)
        root_positions = root_positions.to(dtype)
        lv0 = self._levels[0]
        g = local_rotations[..., lv0, :, :]  # (..., n0, 3, 3); the root level is the root only
        p = root_positions.unsqueeze(-2).expand(*g.shape[:-2], 3)
        rots, poss = [g], [p]
        for lv, ps in zip(self._levels[1:], self._parent_slots, strict=True):
            g_parent = g[..., ps, :, :]
            p_parent = p[..., ps, :]
            off = offsets[..., lv, :]
            p = p_parent + (g_parent @ off.unsqueeze(-1))[..., 0]
            g = g_parent @ local_rotations[..., lv, :, :]
            rots.append(g)
            poss.append(p)
        inv = self._inverse
        return torch.cat(poss, dim=-2)[..., inv, :], torch.cat(rots, dim=-3)[..., inv, :, :]
