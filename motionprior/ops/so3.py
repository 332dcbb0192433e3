"""Rotation helpers (numpy and torch): the SO(3) maps the whole package uses, defined once.

exp / log of rotation vectors, the right Jacobian J_r and its inverse, the derivative of
J_l^T v (for the second-order marker term), the heading / tilt split of a root rotation and the
tilt's Jacobian. Conversions that are not on a solver's hot path come from scipy and roma.
"""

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
    log R = v * theta / sin(theta); the factor uses its Taylor series near 0. v and the trace
    come out of one product with a constant (9, 4) matrix (the solvers call this often).
    """
    vt = r.flatten(-2) @ _constant("log", r.dtype, r.device)  # (..., 4): v, (tr - 1) / 2 + 1/2
    v, c = vt[..., :3], vt[..., 3] - 0.5
    s2 = (v * v).sum(-1)
    small = s2 < 1e-12
    s = torch.sqrt(torch.where(small, torch.ones_like(s2), s2))
    factor = torch.where(small, 1.0 + s2 / 6.0, torch.atan2(s, c) / s)
    return v * factor.unsqueeze(-1)


_CONSTANTS: dict[tuple[str, torch.dtype, torch.device], torch.Tensor] = {}


def _constant(name: str, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """The constant matrices of `so3_log` ("log", (9, 4)) and `skew` ("skew", (3, 9))."""
    key = (name, dtype, device)
    if key not in _CONSTANTS:
        m = torch.zeros(9, 4) if name == "log" else torch.zeros(3, 9)
        if name == "log":  # v = vee(R - R^T) / 2 from R flattened row-major; trace / 2
            for i, (a, b) in enumerate(((7, 5), (2, 6), (3, 1))):
                m[a, i], m[b, i] = 0.5, -0.5
            m[[0, 4, 8], 3] = 0.5
        else:  # [v]_x = [[0, -v2, v1], [v2, 0, -v0], [-v1, v0, 0]], flattened row-major
            for i, (plus, minus) in enumerate(((7, 5), (2, 6), (3, 1))):
                m[i, plus], m[i, minus] = 1.0, -1.0
        with torch.inference_mode(False):  # a normal tensor, which autograd may save
            _CONSTANTS[key] = m.to(dtype=dtype, device=device)
    return _CONSTANTS[key]


def skew(v: torch.Tensor) -> torch.Tensor:
    """(..., 3) -> (..., 3, 3) cross-product matrices [v]_x (one product with a constant)."""
    return (v @ _constant("skew", v.dtype, v.device)).unflatten(-1, (3, 3))


def _exp_coefficients(theta: torch.Tensor, tol: float = 1e-8):
    """t^2 (..., 1, 1), sin t / t, (1 - cos t) / t^2, (t - sin t) / t^3 of |theta| = t, with
    their Taylor series under t^2 < tol."""
    t2 = (theta * theta).sum(-1, keepdim=True).unsqueeze(-1)
    small = t2 < tol
    t2s = torch.where(small, torch.ones_like(t2), t2)
    t = t2s.sqrt()
    s, c = torch.sin(t), torch.cos(t)
    a = torch.where(small, 1.0 - t2 / 6.0, s / t)
    b = torch.where(small, 0.5 - t2 / 24.0, (1.0 - c) / t2s)
    d = torch.where(small, 1.0 / 6.0 - t2 / 120.0, (t - s) / (t2s * t))
    return a, b, d


def so3_exp(theta: torch.Tensor) -> torch.Tensor:
    """(..., 3) rotation vectors -> (..., 3, 3) Exp(theta) = I + sin t / t K + (1 - cos t) / t^2
    K^2 (K = [theta]_x); the values of roma.rotvec_to_rotmat."""
    a, b, _ = _exp_coefficients(theta)
    k = skew(theta)
    eye = torch.eye(3, dtype=theta.dtype, device=theta.device)
    return eye + a * k + b * (k @ k)


def exp_and_right_jacobian(theta: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(..., 3) rotation vectors -> Exp(theta) and J_r(theta), both (..., 3, 3), from one skew
    matrix K: Exp = I + sin t / t K + (1 - cos t) / t^2 K^2, J_r = I - (1 - cos t) / t^2 K +
    (t - sin t) / t^3 K^2 (Exp(theta + d) ~ Exp(theta) Exp(J_r d))."""
    a, b, d = _exp_coefficients(theta)
    k = skew(theta)
    kk = k @ k
    eye = torch.eye(3, dtype=theta.dtype, device=theta.device)
    return eye + a * k + b * kk, eye - b * k + d * kk


def right_jacobian(theta: torch.Tensor) -> torch.Tensor:
    """(..., 3) rotation vectors -> (..., 3, 3) right Jacobians: Exp(t + d) ~ Exp(t) Exp(J_r d)."""
    return exp_and_right_jacobian(theta)[1]


def inverse_right_jacobian(phi: torch.Tensor) -> torch.Tensor:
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


def left_jacobian_transpose_derivative(theta: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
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
    eye = torch.eye(3, dtype=theta.dtype, device=theta.device)
    return (
        _outer(-beta * txv + gamma * (theta * tv - t2 * v), theta)
        + b[..., None] * skew(v)
        + c[..., None] * (_outer(theta, v) + tv[..., None] * eye - 2.0 * _outer(v, theta))
    )


def _outer(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    return x[..., :, None] * y[..., None, :]


def root_tilt(root: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Root tilt x_0 = log(Ry(-heading) R) (B, 3) of root rotations R (B, 3, 3), as
    `split_heading` + `so3_log` give it, with Ry(-heading) (B, 3, 3), the forward axis
    f = R e_z (B, 3) and f_x^2 + f_z^2 (B,): what `root_tilt_jacobian` needs."""
    f = root[..., :, 2]
    ry = heading_rotation(-torch.atan2(f[..., 0], f[..., 2]))
    n2 = (f[..., 0].square() + f[..., 2].square()).clamp_min(1e-12)
    return so3_log(ry @ root), ry, f, n2


def root_tilt_jacobian(
    phi: torch.Tensor, ry: torch.Tensor, f: torch.Tensor, n2: torch.Tensor, w_root: torch.Tensor
) -> torch.Tensor:
    """(B, 3, 3) d x_0 / d theta_root from `root_tilt`'s parts (see `tilt_jacobian`)."""
    a = torch.stack([f[..., 2], torch.zeros_like(n2), -f[..., 0]], dim=-1) / n2.unsqueeze(-1)
    dh = torch.cross(f, a, dim=-1)  # (B, 3): d heading / d omega
    proj = torch.eye(3, dtype=f.dtype, device=f.device).repeat(f.shape[0], 1, 1)
    proj[:, 1, :] -= dh  # I - e_y dh^T
    return inverse_right_jacobian(-phi) @ ry @ proj @ w_root  # J_l^-1(phi) = J_r^-1(-phi)


def tilt_jacobian(root: torch.Tensor, w_root: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Root tilt x_0 = log(Ry(-heading) R) of root rotations R (B, 3, 3) and d x_0 / d theta_root.

    w_root: (B, 3, 3) = R J_r(theta_root), the world angular velocity per unit change of the
    root's rotation vector. With f = R e_z the forward axis, heading h = atan2(f_x, f_z) moves by
    dh = (f x a) . omega (a = (f_z, 0, -f_x) / (f_x^2 + f_z^2)), the tilt T = Ry(-h) R turns by
    nu = Ry(-h) (omega - e_y dh) in the world, and log T by J_l^-1(x_0) nu. Returns x_0 (B, 3)
    and the Jacobian (B, 3, 3).
    """
    parts = root_tilt(root)
    return parts[0], root_tilt_jacobian(*parts, w_root)
