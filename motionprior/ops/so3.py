"""Rotation helpers (numpy and torch): the SO(3) maps the whole package uses, defined once.

exp / log of rotation vectors, the right Jacobian J_r and its inverse, the derivative of
J_l^T v (for the second-order marker term), the heading / tilt split of a root rotation and the
tilt's Jacobian. Conversions that are not on a solver's hot path come from scipy and roma.
"""

from __future__ import annotations

import math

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


#: sin^2 of the angle from vertical within which the forward axis counts as near vertical
#: (10 degrees): there the heading blends in the fallback axis (`heading_direction`)
HEADING_CONE = math.sin(math.radians(10.0)) ** 2


def heading_direction(root_rotation: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """The horizontal direction d (..., 3) whose yaw is the heading of root rotations R
    (..., 3, 3), with what `root_tilt_jacobian` needs: (d, f, u, w, w') -- the forward axis
    f = R e_z, the up axis u = R e_y (both (..., 3)), the fallback weight w and dw / dn2 (...,).

    d = f_h - w f_y u_h, with f_h, u_h the axes' floor projections and n2 = |f_h|^2. Outside a
    10-degree cone about vertical (n2 >= HEADING_CONE) w = 0 exactly and d = f_h: the yaw of
    the forward axis. Inside it the forward axis alone says nothing (prone, supine), and
    w = (1 - n2 / HEADING_CONE)^2 (C1 at the cone's edge) blends in the fallback axis
    -f_y u_h: the up axis, turned so that the head points forward when lying face down and the
    feet when lying face up. d never vanishes while the up axis is at or above the horizon
    (u_y >= 0: then d_h . f_h >= n2, and |d_h| = 1 at n2 = 0), so the heading has no jump
    there. No yaw is continuous on all of SO(3): the singular poses left are head-down ones
    (u_y < 0) whose forward axis is inside the cone.
    """
    f, u = root_rotation[..., :, 2], root_rotation[..., :, 1]
    n2 = f[..., 0].square() + f[..., 2].square()
    inside = n2 < HEADING_CONE
    t = (1.0 - n2 / HEADING_CONE).clamp_min(0.0)
    w = torch.where(inside, t * t, torch.zeros_like(n2))
    dw = torch.where(inside, -2.0 * t / HEADING_CONE, torch.zeros_like(n2))
    g = -f[..., 1:2] * u * torch.tensor([1.0, 0.0, 1.0], dtype=u.dtype, device=u.device)
    fh = f * torch.tensor([1.0, 0.0, 1.0], dtype=f.dtype, device=f.device)
    return fh + w.unsqueeze(-1) * g, f, u, w, dw


def heading_angle(root_rotation: torch.Tensor) -> torch.Tensor:
    """(...,) heading in radians of root rotations (..., 3, 3): the yaw of `heading_direction`."""
    d = heading_direction(root_rotation)[0]
    return torch.atan2(d[..., 0], d[..., 2])


def split_heading(root_rotation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Split R = Ry(heading) @ R_tilt. Returns heading (...,) radians and R_tilt (..., 3, 3).

    The heading is the yaw of the root's forward axis (its local +Z) projected on the floor;
    within 10 degrees of vertical it blends in the up axis (`heading_direction`).
    """
    heading = heading_angle(root_rotation)
    tilt = heading_rotation(-heading) @ root_rotation
    return heading, tilt


def so3_log(r: torch.Tensor) -> torch.Tensor:
    """(..., 3) rotation vectors of rotation matrices (..., 3, 3), exact on [0, pi] in float64
    and float32; differentiable everywhere but at pi (where the log itself jumps).

    theta = atan2(|v|, c) with v = vee(R - R^T) / 2 = sin(theta) axis and c = (tr - 1) / 2 =
    cos(theta): accurate to the dtype's eps on all of [0, pi]. Under pi / 2 the result is
    v theta / sin(theta) (the factor's Taylor series near 0). Over pi / 2 the axis would come
    from v, which vanishes at pi, so it comes from the symmetric part instead: (R + R^T) / 2 -
    c I = (1 - c) n n^T, read off its column of largest diagonal, the sign from v (n . v =
    sin(theta) >= 0; at exactly pi either sign is the same rotation). v and the trace come out
    of one product with a constant (9, 4) matrix (the solvers call this often).
    """
    vt = r.flatten(-2) @ _constant("log", r.dtype, r.device)  # (..., 4): v, (tr - 1) / 2 + 1/2
    v, c = vt[..., :3], vt[..., 3] - 0.5
    s2 = (v * v).sum(-1)
    small = s2 < 1e-12
    s = torch.sqrt(torch.where(small, torch.ones_like(s2), s2))
    theta = torch.atan2(s2.clamp_min(torch.finfo(s2.dtype).tiny).sqrt(), c)  # exact near pi
    factor = torch.where(small, 1.0 + s2 / 6.0, theta / s)
    # over pi / 2: the axis from B = (R + R^T) / 2 - c I = (1 - c) n n^T, column i of max B_ii
    b_diag = torch.diagonal(r, dim1=-2, dim2=-1) - c.unsqueeze(-1)
    i = b_diag.argmax(-1, keepdim=True)  # B_ii >= (1 - c) / 3
    col = 0.5 * (r + r.transpose(-1, -2)).gather(-1, i.unsqueeze(-2).expand(*r.shape[:-1], 1))
    col = col.squeeze(-1) - c.unsqueeze(-1) * torch.zeros_like(v).scatter(-1, i, 1.0)
    # (1 - c) |n_i| = sqrt(B_ii (1 - c)); > 1/3 over pi / 2 (the clamp only guards the other side)
    norm = (b_diag.gather(-1, i).squeeze(-1) * (1.0 - c)).clamp_min(0.25).sqrt()
    axis = col / norm.unsqueeze(-1)
    sign = torch.where((axis * v).sum(-1) < 0, -1.0, 1.0).to(r.dtype)
    return torch.where(
        (c < 0).unsqueeze(-1), axis * (sign * theta).unsqueeze(-1), v * factor.unsqueeze(-1)
    )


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
    `split_heading` + `so3_log` give it, with Ry(-heading) (B, 3, 3) and d heading / d omega
    (B, 3) (omega: the root's world angular velocity): what `root_tilt_jacobian` needs.

    With d = f_h + w g the heading direction (`heading_direction`, g = -f_y u_h) and
    a = (d_z, 0, -d_x) / |d_h|^2, heading h = atan2(d_x, d_z) moves by a . dd, and df = omega x f,
    du = omega x u, dn2 = 2 f_h . df give d h / d omega = f x a + 2 w' (a . g) (f x f_h)
    - w (a . u) (f x e_y) - w f_y (u x a); outside the cone (w = w' = 0) it is f x a.
    """
    d, f, u, w, dw = heading_direction(root)
    ry = heading_rotation(-torch.atan2(d[..., 0], d[..., 2]))
    n2 = (d[..., 0].square() + d[..., 2].square()).clamp_min(torch.finfo(d.dtype).tiny)
    a = torch.stack([d[..., 2], torch.zeros_like(n2), -d[..., 0]], dim=-1) / n2.unsqueeze(-1)
    fh = f * torch.tensor([1.0, 0.0, 1.0], dtype=f.dtype, device=f.device)
    g = -f[..., 1:2] * u * torch.tensor([1.0, 0.0, 1.0], dtype=u.dtype, device=u.device)
    e_y = torch.zeros_like(f)
    e_y[..., 1] = 1.0
    dh = (
        torch.cross(f, a, dim=-1)
        + (2.0 * dw * (a * g).sum(-1)).unsqueeze(-1) * torch.cross(f, fh, dim=-1)
        - (w * (a * u).sum(-1)).unsqueeze(-1) * torch.cross(f, e_y, dim=-1)
        - (w * f[..., 1]).unsqueeze(-1) * torch.cross(u, a, dim=-1)
    )
    return so3_log(ry @ root), ry, dh


def root_tilt_jacobian(
    phi: torch.Tensor, ry: torch.Tensor, dh: torch.Tensor, w_root: torch.Tensor
) -> torch.Tensor:
    """(B, 3, 3) d x_0 / d theta_root from `root_tilt`'s parts (see `tilt_jacobian`)."""
    proj = torch.eye(3, dtype=dh.dtype, device=dh.device).repeat(dh.shape[0], 1, 1)
    proj[:, 1, :] -= dh  # I - e_y dh^T
    return inverse_right_jacobian(-phi) @ ry @ proj @ w_root  # J_l^-1(phi) = J_r^-1(-phi)


def tilt_jacobian(root: torch.Tensor, w_root: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Root tilt x_0 = log(Ry(-heading) R) of root rotations R (B, 3, 3) and d x_0 / d theta_root.

    w_root: (B, 3, 3) = R J_r(theta_root), the world angular velocity per unit change of the
    root's rotation vector. The heading h moves by dh . omega (`root_tilt`), the tilt
    T = Ry(-h) R turns by nu = Ry(-h) (omega - e_y dh) in the world, and log T by
    J_l^-1(x_0) nu. Returns x_0 (B, 3) and the Jacobian (B, 3, 3).
    """
    parts = root_tilt(root)
    return parts[0], root_tilt_jacobian(*parts, w_root)
