"""SO(3) maps at their edges: so3_log against scipy on [0, pi] in float64 and float32, and the
heading / tilt split where the forward axis is vertical (prone, supine).

Rotations here are synthetic (known ground truth): axes drawn at random, angles set exactly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import roma
import torch
from scipy.spatial.transform import Rotation

from motionprior.ops.so3 import (
    HEADING_CONE,
    heading_angle,
    heading_rotation,
    right_jacobian,
    root_tilt,
    so3_exp,
    so3_log,
    split_heading,
    tilt_jacobian,
)

EDGE_ANGLES = [
    math.pi,
    math.pi - 1e-9,
    math.pi - 1e-7,
    math.pi - 1e-5,
    math.pi - 1e-3,
    math.pi / 2 + 1e-9,
    math.pi / 2 - 1e-9,
    1.0,
    1e-3,
    1e-6,
    1e-9,
    0.0,
]
#: float64: a few eps; float32: the input matrix is rounded to float32 (the reference is
#: scipy's log of that same rounded matrix), so a few float32 eps times pi
ATOL = {torch.float64: 1e-14, torch.float32: 1e-6}


def unit_axes(n: int, seed: int = 0) -> np.ndarray:
    a = np.random.default_rng(seed).normal(size=(n, 3))
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def scipy_log(r: torch.Tensor) -> np.ndarray:
    return Rotation.from_matrix(r.double().numpy()).as_rotvec()


def same_rotation_vector(out: np.ndarray, ref: np.ndarray, atol: float) -> None:
    """out == ref, where a rotation by pi may come out as either of its two vectors."""
    err = np.abs(out - ref).max(1)
    at_pi = np.linalg.norm(ref, axis=1) > math.pi - 1e-6
    err = np.where(at_pi, np.minimum(err, np.abs(out + ref).max(1)), err)
    assert err.max() <= atol, (err.max(), atol)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("angle", EDGE_ANGLES)
def test_so3_log_matches_scipy_at_the_edges(angle, dtype):
    axes = unit_axes(300)
    r = torch.tensor(Rotation.from_rotvec(axes * angle).as_matrix(), dtype=dtype)
    out = so3_log(r)
    assert out.dtype == dtype
    same_rotation_vector(out.double().numpy(), scipy_log(r), ATOL[dtype])


def test_so3_log_at_pi_about_x_is_pi_not_zero():
    """The case the sin^2 test used to send to the small-angle branch (gave 0 and 1e-7)."""
    for eps, expect in [(0.0, math.pi), (1e-7, math.pi - 1e-7)]:
        r = torch.tensor(Rotation.from_rotvec([math.pi - eps, 0, 0]).as_matrix())
        out = so3_log(r)
        assert abs(abs(float(out[0])) - expect) < 1e-14 and out[1:].abs().max() < 1e-14


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_so3_log_matches_scipy_on_random_rotations(dtype):
    r = torch.tensor(Rotation.random(2000, random_state=1).as_matrix(), dtype=dtype)
    same_rotation_vector(so3_log(r).double().numpy(), scipy_log(r), ATOL[dtype])
    # and a batch with leading dims
    assert so3_log(r.reshape(20, 100, 3, 3)).shape == (20, 100, 3)


def test_so3_log_inverts_exp_with_identity_jacobian_on_0_to_pi():
    """d log(exp(t)) / dt = I for |t| < pi, on both branches (t under and over pi / 2), and the
    gradient is finite at the identity."""
    axes = unit_axes(6, seed=2)
    for angle in (0.3, 1.4, 1.7, 2.5, math.pi - 1e-3):
        for a in axes:
            t = torch.tensor(a * angle, requires_grad=True)
            jac = torch.autograd.functional.jacobian(lambda x: so3_log(so3_exp(x)), t)
            torch.testing.assert_close(jac, torch.eye(3, dtype=torch.float64), atol=1e-8, rtol=0)
    eye = torch.eye(3, dtype=torch.float64, requires_grad=True)
    so3_log(eye).sum().backward()
    assert torch.isfinite(eye.grad).all()


# ---------------------------------------------------------------- heading at a vertical forward


def pitched(heading: float, pitch: torch.Tensor, roll: float = 0.0) -> torch.Tensor:
    """(n, 3, 3) Ry(heading) Rx(pitch) Rz(roll): pitch +90 deg lays the forward axis (+Z) down
    (prone), -90 deg up (supine)."""
    n = pitch.shape[0]
    rx = roma.rotvec_to_rotmat(torch.stack([pitch, torch.zeros(n), torch.zeros(n)], 1).double())
    rz = roma.rotvec_to_rotmat(torch.tensor([0.0, 0.0, roll], dtype=torch.float64))
    return heading_rotation(torch.full((n,), heading, dtype=torch.float64)) @ rx @ rz


def test_heading_is_the_forward_yaw_outside_the_cone():
    """Outside the 10-degree cone the heading is atan2(f_x, f_z) bit for bit (the features of
    every upright frame are unchanged)."""
    r = torch.tensor(Rotation.random(5000, random_state=3).as_matrix())
    f = r[..., :, 2]
    out = (f[:, 0] ** 2 + f[:, 2] ** 2) >= HEADING_CONE
    assert out.sum() > 4000
    # (atan2 of the same batch: its vectorised and scalar paths may differ in the last bit)
    assert torch.equal(heading_angle(r)[out], torch.atan2(f[:, 0], f[:, 2])[out])


@pytest.mark.parametrize("roll", [0.0, 0.4, -1.2])
@pytest.mark.parametrize("heading", [0.0, 2.0, -3.0])
def test_heading_has_no_jump_from_standing_to_prone_and_supine(heading, roll):
    """Pitching from upright to face down (+90 deg) or face up (-90 deg), with the up axis at or
    above the horizon all the way: the heading moves continuously and lands on the fallback
    axis' yaw, the tilt's rotation vector moves continuously."""

    def largest_steps(n: int) -> tuple[float, float, torch.Tensor, torch.Tensor, torch.Tensor]:
        pitch = torch.linspace(-math.pi / 2, math.pi / 2, n, dtype=torch.float64)
        r = pitched(heading, pitch, roll)
        h, tilt = split_heading(r)
        step = torch.remainder(h.diff() + math.pi, 2 * math.pi) - math.pi
        x = so3_log(tilt)
        return float(step.abs().max()), float(x.diff(dim=0).norm(dim=1).max()), r, h, tilt

    coarse, fine = largest_steps(2001), largest_steps(8001)
    # continuous: the largest step shrinks with the grid (a jump would not), and stays small
    # (grid 1.6e-3 rad; the heading turns by the roll over the cone, up to ~25x the pitch)
    for a, b in zip(coarse[:2], fine[:2], strict=True):
        assert b <= a / 3 and a < 0.05, (a, b)
    _, _, r, h, tilt = fine
    # R = Ry(h) T exactly; without roll, prone / supine keep the standing frame's heading (the
    # head, or the feet, point where the body faced); with it, the head turns with the roll
    torch.testing.assert_close(heading_rotation(h) @ tilt, r, atol=1e-12, rtol=0)
    for i in (0, -1):
        turn = math.remainder(float(h[i]) - heading, 2 * math.pi)
        assert abs(abs(turn) - abs(roll)) < 1e-9, turn


def test_heading_of_exactly_vertical_forward_axis_is_defined():
    """Lying exactly prone, turned to any heading: the heading is that turn, not atan2 of
    round-off (the forward axis' floor projection is ~1e-17)."""
    for turn in np.linspace(-3.0, 3.0, 13):
        r = pitched(float(turn), torch.tensor([math.pi / 2], dtype=torch.float64))
        assert abs(math.remainder(float(heading_angle(r)[0]) - turn, 2 * math.pi)) < 1e-12


def test_tilt_jacobian_matches_autograd_inside_and_outside_the_cone():
    """d x_0 / d theta_root of the solver (root_tilt + root_tilt_jacobian) against autograd on
    root rotations near prone / supine (inside the cone, the up axis above the horizon) and
    upright ones."""
    gen = torch.Generator().manual_seed(4)
    pitch = torch.cat(
        [
            math.pi / 2 + 0.15 * (torch.rand(40, generator=gen, dtype=torch.float64) - 0.5),
            -math.pi / 2 + 0.15 * (torch.rand(40, generator=gen, dtype=torch.float64) - 0.5),
            0.5 * (torch.rand(40, generator=gen, dtype=torch.float64) - 0.5),
        ]
    )
    rolls = 2 * torch.rand(120, generator=gen, dtype=torch.float64) - 1
    r = torch.stack([pitched(0.7 * i, pitch[i : i + 1], float(rolls[i]))[0] for i in range(120)])
    keep = r[:, 1, 1] >= 0  # up axis at or above the horizon
    theta = roma.rotmat_to_rotvec(r[keep])
    x0, jac = tilt_jacobian(r[keep], r[keep] @ right_jacobian(theta))
    torch.testing.assert_close(x0, root_tilt(r[keep])[0])
    ref = torch.stack(
        [
            torch.autograd.functional.jacobian(
                lambda t: so3_log(split_heading(roma.rotvec_to_rotmat(t))[1]), th
            )
            for th in theta
        ]
    )
    torch.testing.assert_close(jac, ref, atol=1e-8, rtol=1e-7)
