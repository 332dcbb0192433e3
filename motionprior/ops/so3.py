"""Small rotation helpers (numpy and torch). Conversions themselves come from scipy and roma."""

from __future__ import annotations

import numpy as np
import roma
import torch


def minimal_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) the smallest rotation taking direction a onto direction b."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1 + 1e-10:  # opposite: turn 180 degrees about any axis perpendicular to a
        axis = np.cross(a, [0.0, 0.0, 1.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [1.0, 0.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def frame_alignment(
    primary: np.ndarray, secondary: np.ndarray, p_to: np.ndarray, s_to: np.ndarray
) -> np.ndarray:
    """(3, 3) rotation taking `primary` onto `p_to` exactly and `secondary` near `s_to`."""

    def frame(p: np.ndarray, s: np.ndarray) -> np.ndarray:
        p = p / np.linalg.norm(p)
        s = s - np.dot(s, p) * p
        s = s / np.linalg.norm(s)
        return np.stack([p, s, np.cross(p, s)], axis=1)

    return frame(p_to, s_to) @ frame(primary, secondary).T


def rotation_angle(r: np.ndarray) -> np.ndarray:
    """(...,) angle in radians of rotation matrices (..., 3, 3)."""
    tr = np.clip((np.trace(r, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)
    return np.arccos(tr)


def geodesic_angle(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(...,) angle in radians between rotations a and b (..., 3, 3), stable near 0 and pi."""
    return roma.rotmat_geodesic_distance(a, b)


def heading_rotation(angle: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation by `angle` (...,) radians about the up axis (+Y)."""
    c, s = torch.cos(angle), torch.sin(angle)
    z, o = torch.zeros_like(angle), torch.ones_like(angle)
    return torch.stack([c, z, s, z, o, z, -s, z, c], dim=-1).reshape(*angle.shape, 3, 3)


def split_heading(root_rotation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Split R = Ry(heading) @ R_tilt. Returns heading (...,) radians and R_tilt (..., 3, 3).

    The heading is the yaw of the root's forward axis (its local +Z) projected on the floor.
    """
    fwd = root_rotation[..., :, 2]
    heading = torch.atan2(fwd[..., 0], fwd[..., 2])
    tilt = heading_rotation(-heading) @ root_rotation
    return heading, tilt


def so3_log(r: torch.Tensor) -> torch.Tensor:
    """(..., 3) rotation vectors of rotation matrices (..., 3, 3), differentiable everywhere but
    at pi (fine for pose errors and tilts, which stay well below it).

    theta = atan2(|v|, (tr - 1) / 2) with v = vee(R - R^T) / 2 = sin(theta) axis, so
    log R = v * theta / sin(theta); the factor uses its Taylor series near 0. About a third of
    the operations of a quaternion round trip, which matters inside the per-frame solver.
    """
    v = 0.5 * torch.stack(
        [r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]],
        dim=-1,
    )
    c = 0.5 * (r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2] - 1.0)
    s2 = (v * v).sum(-1)
    small = s2 < 1e-12
    s = torch.sqrt(torch.where(small, torch.ones_like(s2), s2))
    factor = torch.where(small, 1.0 + s2 / 6.0, torch.atan2(s, c) / s)
    return v * factor.unsqueeze(-1)
