"""The same CMU trial in two formats (ASF/AMC and BVH) gives the same motion."""

from __future__ import annotations

import numpy as np
import torch

from motionprior.data import canonical
from motionprior.data.catalog import has_tpose_first_frame
from motionprior.data.io import load_motion
from motionprior.data.retarget import to_canonical
from motionprior.ops.kinematics import ForwardKinematics
from motionprior.ops.so3 import rotation_angle
from tests.samples import PAIR_01_01, PAIR_02_01

# children of the two ASF bones (thorax, hand) that cgspeed's BVH conversion gives zero length
CGSPEED_DROPPED = {"lowerneck", "lclavicle", "rclavicle", "lhand", "lthumb", "rhand", "rthumb"}


def fk(skeleton, m) -> np.ndarray:
    p, _ = ForwardKinematics(skeleton)(
        torch.as_tensor(m.root_positions), torch.as_tensor(m.local_rotations)
    )
    return p.numpy()


def load_pair(data_dir, pair):
    amc, bvh = (load_motion(data_dir / p) for p in pair)
    if has_tpose_first_frame(bvh):
        bvh = bvh.slice(1)
    n = min(amc.num_frames, bvh.num_frames)
    return amc.slice(0, n), bvh.slice(0, n)


def test_01_01_asf_amc_equals_fairmotion_bvh(data_dir):
    amc, bvh = load_pair(data_dir, PAIR_01_01)
    assert amc.num_frames == 2751  # the BVH's extra first frame is its T-pose
    # Same rotations and root: on one skeleton the joint positions agree within 1 mm.
    d = np.linalg.norm(fk(amc.skeleton, amc) - fk(amc.skeleton, bvh), axis=-1)
    assert d.max() < 1e-3, d.max()
    # The cgspeed BVH skeleton drops two ASF bones (thorax 116.6 mm, hand 98.3 mm); every
    # other offset is the ASF's within 0.01 mm, and joints below the thorax agree as they are.
    off = np.linalg.norm(amc.skeleton.offsets - bvh.skeleton.offsets, axis=1)
    dropped = {amc.skeleton.joint_names[j] for j in np.flatnonzero(off > 1e-5)}
    assert dropped == CGSPEED_DROPPED
    thorax = amc.skeleton.offsets[amc.skeleton.index("lowerneck")]
    assert abs(np.linalg.norm(thorax) - 0.11655) < 1e-4
    below = [amc.skeleton.index(n) for n in ("root", "lfemur", "rtoes", "lowerback", "thorax")]
    own = np.linalg.norm(fk(amc.skeleton, amc) - fk(bvh.skeleton, bvh), axis=-1)
    assert own[:, below].max() < 1e-3
    # After retargeting, the canonical rotations are the same, from geometry alone, except the
    # hands: the hand bone cgspeed drops moves the fingertip, so the hand points elsewhere
    ca, cb = to_canonical(amc), to_canonical(bvh)
    ang = np.degrees(rotation_angle(np.swapaxes(ca.local_rotations, -1, -2) @ cb.local_rotations))
    per_joint = dict(zip(canonical.JOINTS, ang.mean(axis=0), strict=True))
    hands = {j: per_joint.pop(j) for j in ("l_wrist", "r_wrist")}
    print(
        f"\n01_01 AMC vs BVH: canonical rotations {ang.mean():.3f} deg mean; "
        f"worst body joint {max(per_joint.values()):.4f}; wrists {hands}"
    )
    assert max(per_joint.values()) < 0.05
    assert max(hands.values()) < 20


def test_02_01_on_another_subjects_bones_reported(data_dir):
    """TMoCo's 02_01.bvh carries another subject's skeleton: measure how far apart it is."""
    amc, bvh = load_pair(data_dir, PAIR_02_01)
    assert amc.num_frames == bvh.num_frames == 343
    d = np.linalg.norm(fk(amc.skeleton, amc) - fk(bvh.skeleton, bvh), axis=-1)
    off = np.linalg.norm(amc.skeleton.offsets - bvh.skeleton.offsets, axis=1)
    kept = [j for j, n in enumerate(amc.skeleton.joint_names) if n not in CGSPEED_DROPPED]
    ca, cb = to_canonical(amc), to_canonical(bvh)
    ang = np.degrees(rotation_angle(np.swapaxes(ca.local_rotations, -1, -2) @ cb.local_rotations))
    root = np.linalg.norm(amc.root_positions - bvh.root_positions, axis=1)
    per_joint = dict(zip(canonical.JOINTS, ang.mean(axis=0), strict=True))
    girdle = {
        j: round(float(per_joint[j]), 2) for j in per_joint if "collar" in j or "shoulder" in j
    }
    print(
        f"\n02_01 collars and shoulders (deg): {girdle}"
        f"\n02_01 AMC vs TMoCo BVH: joint positions {d.mean() * 100:.1f} cm mean, "
        f"{d.max() * 100:.1f} cm max; root {root.mean() * 100:.1f} cm; bone offsets differ up to "
        f"{off[kept].max() * 1000:.0f} mm (bones cgspeed zeroes excepted); canonical rotations "
        f"{ang.mean():.2f} deg mean, {ang.mean(axis=0).max():.1f} deg worst joint"
    )
    # the same walk, not the same file: close, but clearly not identical
    assert 0.01 < d.mean() < 0.2 and 1.0 < ang.mean() < 15.0
    # the other subject's bones move the girdle by a few degrees (collars 2.7-3.1, shoulders
    # 5-7 on the geometric canonical body; before it, collars 16-17 from a threshold)
    assert max(girdle.values()) < 8.0
