"""Never lose track: multi-start solves, a per-frame health signal, and recovery from it.

A warm-started frame settles in the basin of the previous pose. When that basin is wrong (a
spine and collars swung 90 degrees while six markers stay within 1-2 cm), every later frame
inherits it. Two things here stop that:

- `multi_start`: one frame solved from many starts -- the given guess, the prior's component
  means, each under `headings` root headings about the up axis (a cold frame's subject may
  face anywhere), and any extra candidates (the previous pose) -- the `n` of lowest energy
  solved, the lowest true energy kept. The cold frame uses it; so does a recovery.
- `HealthMonitor`: per frame, the RMS marker residual of the solution against what the markers
  have allowed so far on this sequence (a running baseline of healthy frames, so noisy markers
  raise it), and the largest joint rotation since the previous frame. A frame is *lost* where
  the residual exceeds `recover_factor` x baseline + `recover_residual` metres, or a joint
  turned more than `recover_jump_deg` in one frame.

A lost frame is re-solved by `multi_start` from the markers, the previous pose and the
solution itself (`recover_starts` starts, `recover_max_iter` iterations: a capped budget, so a
stream stays within a few frame intervals even on the frame it recovers, and at most one
recovery per `recover_every` frames per sequence); the lowest true energy (the same energy,
history included) goes on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from motionprior.ops.so3 import heading_rotation, so3_exp, so3_log
from motionprior.recon.energy import FrameEnergy, GroupedPrior
from motionprior.recon.rotations import joint_angles_between

__all__ = ["HealthMonitor", "Picked", "heading_starts", "marker_rms", "multi_start"]


@dataclass
class Picked:
    """The chosen start's solution, shaped like a solver result: x (B, n_q), f (B,), n_iter."""

    x: Tensor
    f: Tensor
    n_iter: Tensor


def heading_starts(q: Tensor, headings: int) -> Tensor:
    """(B, H, n_q): q with its root rotation turned about the up axis by 2 pi h / H, h < H
    (h = 0 is q itself); the root position stays."""
    if headings <= 1:
        return q[:, None]
    angles = torch.arange(headings, dtype=q.dtype, device=q.device) * (2 * math.pi / headings)
    turn = heading_rotation(angles)  # (H, 3, 3)
    root = so3_exp(q[:, 3:6])  # (B, 3, 3)
    out = q[:, None].repeat(1, headings, 1)
    out[:, :, 3:6] = so3_log(turn[None] @ root[:, None])
    out[:, 0] = q
    return out


def multi_start(
    solver,
    q0: Tensor,
    frame: tuple,
    history: Tensor,
    n: int,
    max_iter: int,
    extra: list[Tensor] = (),
) -> Picked:
    """Solve the frame of FrameSolver `solver` from many starts and keep the lowest energy.

    q0 (B, n_q): the usual guess; frame: (c_pos, c_rot, weight) of the B problems; history
    (B, k D) the previous poses (k = 0 on a cold frame). Starts: q0 and q0 with its joints at
    each component mean of the sequence's prior, each under `config.cold_headings` headings,
    then `extra` candidates (each (B, n_q)). q0 and the extras are always solved, with the
    other starts of lowest energy up to `n` in all; the solution of lowest energy is returned
    (so never worse than q0's own solve).
    """
    r, cfg = solver.r, solver.r.config
    c_pos, c_rot, weight = frame
    B, D = q0.shape[0], r.featurizer.dim
    k = history.shape[1] // D
    means = [p.means[:, :D] for p in r.group_priors]
    K = min(m.shape[0] for m in means)
    cand = torch.stack([m[:K, 3:] for m in means]).to(q0)[solver.groups]  # (B, K, D - 3)
    starts = q0[:, None].repeat(1, K + 1, 1)
    starts[:, 1:, 6:] = cand  # start 0: q0's own joints
    H = max(1, int(cfg.cold_headings))
    starts = heading_starts(starts.reshape(B * (K + 1), -1), H)  # (B (K+1), H, n_q)
    starts = starts.reshape(B, K + 1, H, -1).transpose(1, 2).reshape(B, H * (K + 1), -1)
    fixed = [q0, *extra]  # always solved
    starts = torch.cat([torch.stack(fixed, 1), starts[:, 1:]], dim=1)  # (B, S, n_q)
    S = starts.shape[1]
    n = max(len(fixed), min(n, S))

    def expanded(c: int):
        """The frame's problems with every sequence repeated c times (rows b*c .. b*c+c-1)."""

        def each(x):
            return None if x is None else x.repeat_interleave(c, dim=0)

        skel = [s for s in solver.energy_skeletons for _ in range(c)]
        prior = GroupedPrior([h[k] for h in r.by_history], each(solver.groups))
        return FrameEnergy(r, skel), each(c_pos), each(c_rot), each(weight), each(history), prior

    energy, cp, cr, w, hist, prior = expanded(S)
    with torch.no_grad():
        e0 = energy(starts.reshape(B * S, -1), cp, cr, w, hist, prior)
    e0 = e0.view(B, S).clone()
    e0[:, : len(fixed)] = -math.inf
    best = e0.topk(n, dim=1, largest=False).indices  # (B, n)
    rows = torch.arange(B, device=best.device)
    q = starts[rows[:, None], best].reshape(B * n, -1)
    energy, cp, cr, w, hist, prior = expanded(n)
    saved = solver.max_iter_next
    solver.max_iter_next = max_iter
    try:
        res = solver._solve(energy, q, cp, cr, w, hist, prior)
    finally:
        solver.max_iter_next = saved
    f = res.f.detach()
    pick = f.view(B, n).argmin(1) + n * torch.arange(B, device=f.device)
    n_iter = res.n_iter[pick.to(res.n_iter.device)]
    return Picked(res.x.detach()[pick.to(res.x.device)], f[pick], n_iter)


def marker_rms(energy: FrameEnergy, q: Tensor, c_pos: Tensor, weight: Tensor) -> Tensor:
    """(B,) RMS distance (metres) of the present markers of q's pose from their targets."""
    r = energy.r
    local = energy.rotations(q)
    pos, rot = r.fk(q[:, :3], local, energy.offsets)
    mp, _ = r.marker_layer(pos, rot)
    d2 = (weight * (mp - c_pos).square().sum(-1)).sum(-1)
    return (d2 / weight.sum(-1).clamp_min(1)).sqrt()


class HealthMonitor:
    """Per-sequence health of a frame-by-frame solve (see the module docstring).

    check(q, q_last, energy, c_pos, weight) -> (lost (B,) bool, residual (B,) m, jump (B,) rad);
    update(residual, healthy) folds the healthy frames' residuals into the baseline.
    """

    def __init__(self, config, B: int, device, dtype):
        self.cfg = config
        self.baseline = torch.full((B,), math.nan, dtype=dtype, device=device)
        self.since = torch.full((B,), 10**9, dtype=torch.long, device=device)  # last recovery

    def check(self, q: Tensor, q_last: Tensor | None, energy, c_pos: Tensor, weight: Tensor):
        cfg = self.cfg
        res = marker_rms(energy, q, c_pos, weight)
        base = torch.nan_to_num(self.baseline, nan=0.0)
        lost = res > cfg.recover_factor * base + cfg.recover_residual
        jump = torch.zeros_like(res)
        if q_last is not None:
            jump = joint_angles_between(q, q_last).amax(1)
            lost |= jump > math.radians(cfg.recover_jump_deg)
        return lost, res, jump

    def residual_lost(self, residual: Tensor, rows: Tensor) -> Tensor:
        """(R,) whether residuals (R,) of sequences `rows` (R,) fail the residual test."""
        base = torch.nan_to_num(self.baseline[rows], nan=0.0)
        return residual > self.cfg.recover_factor * base + self.cfg.recover_residual

    def update(self, residual: Tensor, healthy: Tensor) -> None:
        first = torch.isnan(self.baseline)
        ema = torch.where(first, residual, 0.9 * self.baseline + 0.1 * residual)
        self.baseline = torch.where(healthy, ema, self.baseline)
        self.since += 1
