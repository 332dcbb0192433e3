"""Pose vectors and windows, and their exact inverse."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from motionprior.data import canonical
from motionprior.data.catalog import Catalog
from motionprior.features import PoseFeaturizer, mirror_poses, windows
from motionprior.ops.kinematics import ForwardKinematics


@pytest.fixture(scope="module")
def mixed_walks(data_dir):
    cat = Catalog.read(data_dir)
    walking = cat.select(category="walking")
    clips = (
        walking.select(skeleton="cmu-asf").clips[:2]
        + walking.select(skeleton="bandai-bvh").clips[:2]
    )
    return [cat.load(c, fps=60) for c in clips]


def test_features_motion_features_is_exact(mixed_walks):
    f = PoseFeaturizer.fit(mixed_walks)
    for m in mixed_walks:
        feats = f.from_motion(m)
        back = f.to_motion(feats, m.skeleton, m.fps)
        again = f.from_motion(back)
        assert torch.allclose(again.pose, feats.pose, atol=1e-10)
        assert torch.allclose(again.heading, feats.heading, atol=1e-12)
        assert np.allclose(back.root_positions, m.root_positions)
        # the motion itself is restored too: heading and root included
        assert np.abs(back.local_rotations - m.local_rotations).max() < 1e-9


def test_heading_is_not_in_the_pose(mixed_walks):
    """Turning a motion about the vertical changes heading only, not the pose vectors."""
    f = PoseFeaturizer.fit(mixed_walks)
    m = mixed_walks[0]
    turn = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # 90 deg about +Y
    rots = m.local_rotations.copy()
    rots[:, 0] = turn @ rots[:, 0]
    p0, h0 = f.encode(torch.as_tensor(m.local_rotations))
    p1, h1 = f.encode(torch.as_tensor(rots))
    assert torch.allclose(p0, p1, atol=1e-9)
    dh = torch.remainder(h1 - h0 + np.pi, 2 * np.pi) - np.pi
    assert torch.allclose(dh, torch.full_like(dh, np.pi / 2), atol=1e-9)


def test_non_moving_joints_are_masked(mixed_walks, data_dir):
    """Neuron's rig has no toe joint: its canonical toes never move and are left out."""
    cat = Catalog.read(data_dir)
    golf = [cat.load(c, fps=60) for c in cat.select(skeleton="neuron-bvh-59").clips[:2]]
    f = PoseFeaturizer.fit(golf)
    toes = {canonical.INDEX["l_toe"], canonical.INDEX["r_toe"]}
    assert not toes & set(f.moving)
    assert f.dim == 3 * (1 + len(f.moving)) == 3 * 20
    f_all = PoseFeaturizer.fit(mixed_walks + golf)
    assert toes <= set(f_all.moving)  # CMU and Bandai move them
    x = f.from_motion(golf[0]).pose
    assert np.allclose(
        f.to_motion(f.from_motion(golf[0]), golf[0].skeleton, 60).local_rotations,
        golf[0].local_rotations,
    )
    assert x.shape[1] == f.dim


def test_windows_stack_previous_poses():
    x = torch.arange(20.0).reshape(10, 2)
    w = windows(x, 2)
    assert w.shape == (8, 6)
    assert torch.equal(w[0], torch.tensor([4.0, 5, 2, 3, 0, 1]))  # [x_2, x_1, x_0]
    assert windows(x, 0).shape == (10, 2)
    assert windows(x[:2], 2).shape == (0, 6)


def test_decode_is_differentiable_and_batched(mixed_walks):
    f = PoseFeaturizer.fit(mixed_walks)
    x = f.from_motion(mixed_walks[0]).pose[:6].clone().reshape(2, 3, -1).requires_grad_(True)
    r = f.decode(x)
    assert r.shape == (2, 3, f.num_joints, 3, 3)
    r[..., 2, 1, 0].sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all()
    with pytest.raises(ValueError, match="pose vectors"):
        f.decode(torch.zeros(f.dim + 1))
    state = PoseFeaturizer.from_state_dict(f.state_dict())
    assert state.moving == f.moving and np.allclose(state.fixed, f.fixed)


def _symmetric(skeleton):
    """The skeleton with each left bone's mirror image as its right bone (and spine bones on
    the mid-plane): the body whose mirror image is itself."""
    offsets = skeleton.offsets.copy()
    flip = np.array([-1.0, 1.0, 1.0])
    for i, name in enumerate(canonical.JOINTS):
        if name.startswith("l_"):
            offsets[canonical.INDEX[canonical.LEFT_RIGHT[name]]] = offsets[i] * flip
        elif not name.startswith("r_"):
            offsets[i, 0] = 0.0
    return replace(skeleton, offsets=offsets)


def test_mirrored_poses_are_the_mirror_image(mixed_walks):
    """On a left-right symmetric body, the mirrored pose vectors put every joint at the mirror
    image (x -> -x) of where the original puts its twin; mirroring twice is the identity."""
    f = PoseFeaturizer.full(len(canonical.JOINTS))
    twin = [canonical.INDEX[canonical.LEFT_RIGHT.get(n, n)] for n in canonical.JOINTS]
    for m in mixed_walks:
        pose = f.from_motion(m).pose[:50]
        mirrored = mirror_poses(pose, f)
        assert torch.allclose(mirror_poses(mirrored, f), pose)
        assert not torch.allclose(mirrored, pose, atol=1e-3)
        fk = ForwardKinematics(_symmetric(m.skeleton))
        root = torch.zeros(len(pose), 3, dtype=torch.float64)
        p, _ = fk(root, f.decode(pose))
        q, _ = fk(root, f.decode(mirrored))
        flip = torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64)
        assert torch.allclose(q, p[:, twin] * flip, atol=1e-9)


def test_mirroring_needs_both_sides_of_the_layout():
    f = PoseFeaturizer(len(canonical.JOINTS), [canonical.INDEX["l_elbow"]])
    with pytest.raises(ValueError, match="r_elbow"):
        mirror_poses(torch.zeros(2, f.dim), f)
