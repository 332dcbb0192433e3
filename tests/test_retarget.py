"""Retargeting onto the canonical body: every clip, every rig, positions kept, frames free."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from motionprior.data import canonical
from motionprior.data.catalog import Catalog
from motionprior.data.io import load_motion
from motionprior.data.motion import Motion
from motionprior.data.retarget import build_tpose, from_canonical, hinge_axes, to_canonical
from motionprior.data.rigs import detect_rig, load_rig
from motionprior.data.skeleton import Skeleton
from motionprior.ops.kinematics import ForwardKinematics
from motionprior.ops.so3 import rotation_angle
from tests.samples import SMALL_BVH, one_per_rig


def fk(m):
    lt = None if m.local_translations is None else torch.as_tensor(m.local_translations)
    p, r = ForwardKinematics(m.skeleton)(
        torch.as_tensor(m.root_positions), torch.as_tensor(m.local_rotations), lt
    )
    return p.numpy(), r.numpy()


def check_canonical(m: Motion) -> None:
    assert m.skeleton.joint_names == canonical.JOINTS
    r = m.local_rotations
    assert np.isfinite(r).all() and np.isfinite(m.root_positions).all()
    assert np.abs(r @ np.swapaxes(r, -1, -2) - np.eye(3)).max() < 1e-9
    assert np.allclose(np.linalg.det(r), 1.0)


def test_sample_of_every_rig_retargets(data_dir):
    cat = Catalog.read(data_dir)
    for clip in one_per_rig(data_dir):
        check_canonical(cat.load(clip, fps=60))


@pytest.mark.slow
def test_every_catalog_clip_retargets(data_dir):
    cat = Catalog.read(data_dir)
    for clip in cat:
        check_canonical(cat.load(clip))


def test_every_rig_is_detected_from_its_joint_names(data_dir):
    for clip in one_per_rig(data_dir):
        m = load_motion(data_dir / clip.path, asf=data_dir / clip.asf if clip.asf else None)
        assert detect_rig(m.skeleton).name == clip.skeleton


def test_canonical_joints_sit_on_the_native_ones(data_dir):
    """Where a canonical joint follows a native one, FK puts them in the same place."""
    cat = Catalog.read(data_dir)
    for clip in one_per_rig(data_dir):
        rig = load_rig(clip.skeleton)
        native = cat.load(clip, retarget=False)
        pn, _ = fk(native)
        pc, _ = fk(cat.load(clip))
        for c in canonical.JOINTS:
            n = rig.native(c)
            if n is None:
                continue
            err = np.linalg.norm(
                pc[:, canonical.INDEX[c]] - pn[:, native.skeleton.index(n)], axis=-1
            )
            # bones point where the rig's do: only a skipped native joint between two mapped
            # ones (CMU's upper neck) changes a bone's length, by millimetres to 2 cm
            assert err.max() < 0.025, (clip.skeleton, c, err.max())


def test_identity_is_the_canonical_tpose(data_dir):
    """Identity canonical rotations put every bone along its T-pose direction: arms out along
    +-X, legs down, spine up, feet forward (the canonical offsets are the bones' directions)."""
    cat = Catalog.read(data_dir)
    for clip in one_per_rig(data_dir):
        sk = cat.load(clip).skeleton
        for c, (_, _, want) in zip(canonical.JOINTS, canonical.CANONICAL, strict=True):
            child = canonical.PRIMARY_CHILD[c]
            if child is None or c == "pelvis":
                continue
            bone = sk.offsets[canonical.INDEX[child]]
            if np.linalg.norm(bone) < 0.01:
                continue
            angle = np.degrees(np.arccos(np.clip(bone @ want / np.linalg.norm(bone), -1, 1)))
            # exact for every bone the canonical frame is aimed along; the chest (shoulder line
            # and the spine below: cgspeed's chest has no bone of its own) and the ankle (carried
            # by its rig joint while the toe bends) keep their segment's shape: the neck leans
            # forward (Boxing's chest curves 28 degrees), the foot points
            tol = {"spine2": 30.0, "l_ankle": 15.0, "r_ankle": 15.0}.get(c, 1e-3)
            assert angle < tol, (clip.skeleton, c, angle)
        foot = sk.offsets[canonical.INDEX["l_toe"]]
        assert foot[2] > 0.9 * np.hypot(foot[0], foot[2])  # points forward


def test_same_posture_same_canonical_rotations_whatever_the_joint_frames(data_dir):
    """Re-express every joint of a rig in an arbitrary constant frame (as other exporters do):
    the native rotations all change, the canonical ones do not."""
    m = load_motion(data_dir / SMALL_BVH)
    sk = m.skeleton
    q = Rotation.random(sk.num_joints, random_state=3).as_matrix()
    par = np.array(sk.parents)
    qp = np.where(par[:, None, None] >= 0, q[np.maximum(par, 0)], np.eye(3))
    # new local L' = Qp^T L Q, new offsets o' = Qp^T o: the same positions, other frames
    local = np.swapaxes(qp, -1, -2) @ m.local_rotations @ q
    offsets = (np.swapaxes(qp, -1, -2) @ sk.offsets[..., None])[..., 0]
    ends = {j: q[j].T @ v for j, v in sk.end_sites.items()}
    other = Motion(
        m.name,
        m.fps,
        Skeleton(sk.joint_names, sk.parents, offsets, sk.channels, ends),
        m.root_positions,
        local,
    )
    assert np.abs(fk(other)[0] - fk(m)[0]).max() < 1e-9
    assert np.degrees(rotation_angle(np.swapaxes(local, -1, -2) @ m.local_rotations)).mean() > 30
    rig = load_rig("cmu-bvh-31")  # the same names: the same map, no rest pose to give
    other_rig = rig
    a, b = to_canonical(m, rig), to_canonical(other, other_rig)
    ang = np.degrees(rotation_angle(np.swapaxes(a.local_rotations, -1, -2) @ b.local_rotations))
    assert ang.max() < 1e-4  # arccos near 0 turns float64 round-off into ~1e-5 deg


# rig families (clips of one capture setup)
FAMILIES = [
    ["cmu-asf", "cmu-bvh-31", "cmu-bvh-31-2008", "cmu-bvh-31-max"],
    ["bandai-bvh"],
    ["iclone-cc-bvh"],
    ["boxing-toes-bvh-20"],
    ["neuron-bvh-59", "neuron-bvh-60-ref"],
]


def hinge_errors(cat, family, max_clips) -> dict[str, float]:
    """Angle (deg) between each hinge's measured flexion axis and the canonical one."""
    axes = hinge_axes([cat.load(c) for c in cat.select(skeleton=family).clips[:max_clips]])
    out = {}
    for limb, (hinge, want) in canonical.HINGES.items():
        if hinge not in axes:
            continue
        # the part of the axis along the limb (e.g. forearm pronation) is not what a twist sets
        d = canonical.T_DIRECTIONS[canonical.INDEX[limb]]
        a = axes[hinge] - (axes[hinge] @ d) * d
        out[hinge] = float(
            np.degrees(np.arccos(np.clip(a @ np.asarray(want) / np.linalg.norm(a), -1, 1)))
        )
    return out


def test_hinges_flex_about_the_canonical_axes(data_dir):
    """Knees flex about +X and elbows about -/+Y on CMU and Bandai data alike (no rig number
    sets this: the twist of the limbs comes from their hinge planes)."""
    cat = Catalog.read(data_dir)
    for family in FAMILIES[:2]:
        errs = hinge_errors(cat, family, 8)
        assert len(errs) == 4 and max(errs.values()) < 15, (family, errs)


@pytest.mark.slow
def test_hinges_of_every_family_flex_about_the_canonical_axes(data_dir):
    """Every rig family, with nothing calibrated: hinges flex about the canonical axes."""
    cat = Catalog.read(data_dir)
    for family in FAMILIES:
        errs = hinge_errors(cat, family, 40)
        assert max(errs.values()) < 5, (family, errs)


def test_back_to_the_native_rig(data_dir):
    """from_canonical(to_canonical(m)) puts every mapped native joint back where it was (the
    canonical frames are not the rig's: its own twist distribution is not restored, where its
    bones point is), the pelvis exactly."""
    cat = Catalog.read(data_dir)
    for clip in one_per_rig(data_dir):
        native = cat.load(clip, retarget=False).slice(0, 60)
        tp = build_tpose(load_rig(clip.skeleton), native)
        back = from_canonical(to_canonical(native, tpose=tp), tp, native.skeleton)
        (p1, _), (p2, _) = fk(native), fk(back)
        idx = [tp.native_index[c] for c in canonical.JOINTS if c in tp.native_index]
        err = np.linalg.norm(p1[:, idx] - p2[:, idx], axis=-1)
        assert err.max() < 0.03, (clip.skeleton, err.max())
        pelvis = tp.native_index["pelvis"]
        assert np.abs(p1[:, pelvis] - p2[:, pelvis]).max() < 1e-9
