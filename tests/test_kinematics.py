"""Batched FK against an independent joint-by-joint scipy computation, on every rig."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from motionprior.data.io import load_motion
from motionprior.ops import kinematics as kin
from motionprior.ops.kinematics import ForwardKinematics
from tests.samples import SMALL_BVH, one_per_rig

CUDA = pytest.param(
    "cuda",
    marks=[
        pytest.mark.cuda,
        pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device"),
    ],
)
DEVICES = ["cpu", CUDA]  # the CUDA case is reported as skipped where there is no device


def scipy_fk(m) -> tuple[np.ndarray, np.ndarray]:
    """Joint by joint, with scipy Rotation: the obvious loop FK is checked against."""
    T, J = m.num_frames, m.skeleton.num_joints
    offsets = m.joint_offsets()
    glob: list[Rotation] = [None] * J  # type: ignore[list-item]
    pos = np.zeros((T, J, 3))
    for j, p in enumerate(m.skeleton.parents):
        local = Rotation.from_matrix(m.local_rotations[:, j])
        if p < 0:
            glob[j], pos[:, j] = local, m.root_positions
        else:
            glob[j] = glob[p] * local
            pos[:, j] = pos[:, p] + glob[p].apply(offsets[:, j])
    return pos, np.stack([g.as_matrix() for g in glob], axis=1)


def torch_fk(m, dtype=torch.float64, device="cpu"):
    fk = ForwardKinematics(m.skeleton).to(device)
    lt = (
        None if m.local_translations is None else torch.as_tensor(m.local_translations, dtype=dtype)
    )
    return fk(
        torch.as_tensor(m.root_positions, dtype=dtype, device=device),
        torch.as_tensor(m.local_rotations, dtype=dtype, device=device),
        None if lt is None else lt.to(device),
    )


def test_fk_matches_scipy_on_every_rig(data_dir):
    for clip in one_per_rig(data_dir):
        m = load_motion(data_dir / clip.path, asf=data_dir / clip.asf if clip.asf else None)
        ref_pos, ref_rot = scipy_fk(m)
        pos, rot = torch_fk(m)
        assert np.abs(pos.numpy() - ref_pos).max() < 1e-6, clip.skeleton
        assert np.abs(rot.numpy() - ref_rot).max() < 1e-9, clip.skeleton


@pytest.mark.parametrize("device", DEVICES)
def test_batch_dims_dtypes_devices(data_dir, device):
    m = load_motion(data_dir / SMALL_BVH).slice(0, 100)
    pos64, rot64 = torch_fk(m, torch.float64, device)
    pos32, rot32 = torch_fk(m, torch.float32, device)
    assert pos32.dtype == torch.float32 and pos32.device.type == device
    assert (pos32.double() - pos64).abs().max() < 1e-5
    fk = ForwardKinematics(m.skeleton).to(device)
    r = torch.as_tensor(m.local_rotations, device=device).reshape(4, 25, -1, 3, 3)
    p0 = torch.as_tensor(m.root_positions, device=device).reshape(4, 25, 3)
    pos_b, rot_b = fk(p0, r)
    assert pos_b.shape == (4, 25, m.skeleton.num_joints, 3)
    assert torch.allclose(pos_b.reshape(100, -1, 3), pos64, atol=1e-12)
    assert torch.allclose(rot_b.reshape(100, -1, 3, 3), rot64, atol=1e-12)


def test_gradients_flow_and_match_finite_differences(data_dir):
    m = load_motion(data_dir / SMALL_BVH).slice(0, 2)
    fk = ForwardKinematics(m.skeleton)
    rotvec = torch.tensor(
        Rotation.from_matrix(m.local_rotations.reshape(-1, 3, 3)).as_rotvec().reshape(2, -1, 3),
        requires_grad=True,
    )
    root = torch.as_tensor(m.root_positions).requires_grad_(True)

    def f(rv, r0):
        import roma

        pos, rot = fk(r0, roma.rotvec_to_rotmat(rv))
        return pos.sum(dim=(-1, -2)) + rot[..., 0, 0].sum(-1)

    assert torch.autograd.gradcheck(f, (rotvec, root), eps=1e-6, atol=1e-5)


def test_bad_shapes_are_refused(data_dir):
    m = load_motion(data_dir / SMALL_BVH)
    fk = ForwardKinematics(m.skeleton)
    with pytest.raises(ValueError, match="local_rotations"):
        fk(torch.zeros(3), torch.eye(3).expand(5, 3, 3))


def test_small_batch_and_level_paths_agree_with_gradients(data_dir):
    """Batches under SMALL_BATCH take plain autograd, larger ones _LevelFK's analytic backward:
    same poses and the same gradients (root, rotations, offsets) on a real clip."""
    m = load_motion(data_dir / "cyun9601__CMU-MOCAP-Data/data/CMU/asfamc/subjects/01/01_01.amc")
    fk = ForwardKinematics(m.skeleton)
    n = kin.SMALL_BATCH + 5
    outs = []
    for run in (kin._small_batch_fk, kin._LevelFK.apply):
        root = torch.as_tensor(m.root_positions[:n]).requires_grad_(True)
        local = torch.as_tensor(m.local_rotations[:n]).requires_grad_(True)
        off = fk.offsets.clone().requires_grad_(True)
        pos, rot = run(root, local, off, fk._plan)
        (pos.square().sum() + (rot * torch.arange(9.0).view(3, 3)).sum()).backward()
        outs.append((pos, rot, root.grad, local.grad, off.grad))
    for a, b in zip(*outs, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-10)
