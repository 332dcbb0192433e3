"""Markersets: the paper's full18 and sparse6, on the canonical and on native skeletons."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from motionprior.data.catalog import Catalog
from motionprior.data.rigs import load_rig
from motionprior.ops.kinematics import ForwardKinematics
from motionprior.recon.markers import load_markerset, markerset_from_dict, synthesize_markers


def test_markersets_by_body_part():
    full, sparse = load_markerset("full18"), load_markerset("sparse6")
    assert len(full) == 18 and len(sparse) == 6
    assert set(sparse.names) == {"head", "pelvis", "l_wrist", "r_wrist", "l_ankle", "r_ankle"}
    assert {m.part for m in full.markers} == {
        "torso",
        "left_arm",
        "right_arm",
        "left_leg",
        "right_leg",
    }
    assert set(sparse.names) <= set(full.names)
    with pytest.raises(KeyError, match="unknown markerset"):
        load_markerset("full99")


def test_markers_follow_their_joints(data_dir):
    cat = Catalog.read(data_dir)
    m = cat.load(cat.select(skeleton="cmu-asf", category="walking").clips[0]).slice(0, 200)
    pos, rot = ForwardKinematics(m.skeleton)(
        torch.as_tensor(m.root_positions), torch.as_tensor(m.local_rotations)
    )
    mp, mr = synthesize_markers(m, load_markerset("full18"))
    assert mp.shape == (200, 18, 3) and mr.shape == (200, 18, 3, 3)
    j = m.skeleton.index("l_wrist")
    k = load_markerset("full18").names.index("l_wrist")
    assert np.allclose(mp[:, k], pos[:, j].numpy()) and np.allclose(mr[:, k], rot[:, j].numpy())


def test_marker_offsets_are_in_the_joint_frame(data_dir):
    cat = Catalog.read(data_dir)
    m = cat.load(cat.select(skeleton="cmu-asf").clips[0]).slice(0, 50)
    ms = markerset_from_dict(
        {"name": "t", "parts": {"a": {"hand": {"joint": "l_wrist", "offset": [0.1, 0, 0]}}}}
    )
    base = markerset_from_dict({"name": "t", "parts": {"a": {"hand": {"joint": "l_wrist"}}}})
    (p1, r1), (p0, _) = synthesize_markers(m, ms), synthesize_markers(m, base)
    assert np.allclose(p1 - p0, r1[..., 0] * 0.1)


def test_markers_resolve_on_a_native_skeleton(data_dir):
    """On the native rig (through its joint map) marker positions equal the canonical ones."""
    cat = Catalog.read(data_dir)
    clip = cat.select(skeleton="cmu-bvh-31").clips[0]
    native, canon = cat.load(clip, retarget=False), cat.load(clip)
    ms = load_markerset("sparse6")
    pn, _ = synthesize_markers(native, ms, load_rig(clip.skeleton))
    pc, _ = synthesize_markers(canon, ms)
    head = ms.names.index("head")
    others = [i for i in range(len(ms)) if i != head]
    assert np.abs(pn[:, others] - pc[:, others]).max() < 1e-6
    bandai = load_rig("bandai-bvh")
    no_neck = replace(bandai, joints={**bandai.joints, "neck": {"at": "Neck"}})  # neck static
    skel = cat.load(cat.select(skeleton="bandai-bvh").clips[0], retarget=False).skeleton
    with pytest.raises(KeyError, match="no native joint"):
        load_markerset("full18").resolve(skel, no_neck)
