"""Rotation-vector bookkeeping of the unknowns q that keeps the solver on SO(3).

q = [root position (3), root rotation vector (3), one rotation vector per moving joint]. A
rotation vector is a chart of SO(3) that wraps at |v| = pi (v and v (1 - 2 pi / |v|) are the
same rotation): adding vectors across the wrap, or extrapolating q_{t-1} + (q_{t-1} - q_{t-2})
when one of the two was re-expressed, moves the pose far from where it was. These helpers
compose rotations instead (`motionprior.ops.so3`'s exp / log / right Jacobian).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from motionprior.ops.so3 import right_jacobian, so3_exp, so3_log

__all__ = ["extrapolate", "joint_angles_between", "retract", "wrap_rotvecs"]

#: a rotation block whose step is larger than this (radians) is applied multiplicatively
LARGE_STEP = 0.1


def _blocks(q: Tensor) -> Tensor:
    """(B, n_q) -> (B, R, 3) the rotation vectors of q (the root's first)."""
    return q[:, 3:].reshape(q.shape[0], -1, 3)


def wrap_rotvecs(q: Tensor) -> Tensor:
    """(B, n_q) q with every rotation vector re-expressed within |v| <= pi (same rotation)."""
    rv = _blocks(q)
    angle = rv.norm(dim=-1, keepdim=True)
    over = angle > math.pi
    if not bool(over.any()):
        return q
    wrapped = torch.where(over, rv * (1 - 2 * math.pi / angle.clamp_min(1e-12)), rv)
    return torch.cat([q[:, :3], wrapped.reshape(q.shape[0], -1)], dim=1)


def retract(q: Tensor, step: Tensor, large: float = LARGE_STEP) -> Tensor:
    """q (B, n_q) moved by a solver step (B, n_q) given in q's coordinates, staying on SO(3).

    Positions add. A rotation block v whose step d is small adds (v + d, then re-expressed
    within |v| <= pi); one whose step is larger than `large` radians (or that would cross the
    wrap) is applied multiplicatively, R <- Exp(v) Exp(J_r(v) d): the same move to first order
    (Exp(v + d) ~ Exp(v) Exp(J_r(v) d)), but a rotation of |J_r d| whatever |v| is, with the
    result re-expressed by the log (|v| <= pi).
    """
    v, d = _blocks(q), _blocks(step)
    added = v + d
    big = (d.norm(dim=-1) > large) | (added.norm(dim=-1) > math.pi)
    if bool(big.any()):
        vb, db = v[big], d[big]
        r = so3_exp(vb) @ so3_exp((right_jacobian(vb) @ db[..., None])[..., 0])
        added = added.clone()
        added[big] = so3_log(r)
    out = torch.cat([q[:, :3] + step[:, :3], added.reshape(q.shape[0], -1)], dim=1)
    return wrap_rotvecs(out)


def extrapolate(q_last: Tensor, q_before: Tensor) -> Tensor:
    """(B, n_q) the warm start for the next frame at constant velocity, composed on SO(3):
    p + (p - p_before) for the root position, Exp(v) Exp(log(Exp(v_before)^T Exp(v))) for
    every rotation (the last frame's relative rotation applied once more, in its local frame),
    re-expressed within |v| <= pi. Never jumps across the rotation-vector wrap."""
    v, vb = _blocks(q_last), _blocks(q_before)
    r, rb = so3_exp(v), so3_exp(vb)
    rel = rb.transpose(-1, -2) @ r
    nxt = so3_log(r @ rel)
    pos = 2 * q_last[:, :3] - q_before[:, :3]
    return wrap_rotvecs(torch.cat([pos, nxt.reshape(q_last.shape[0], -1)], dim=1))


def joint_angles_between(q_a: Tensor, q_b: Tensor) -> Tensor:
    """(B, R) angle (radians) between the rotations of q_a and q_b (B, n_q), block by block."""
    ra, rb = so3_exp(_blocks(q_a)), so3_exp(_blocks(q_b))
    rel = ra.transpose(-1, -2) @ rb
    c = ((rel.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
    s = so3_log(rel).norm(dim=-1)  # accurate for small angles, where acos is not
    return torch.where(c > 0.9, s, torch.acos(c))
