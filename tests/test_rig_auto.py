"""Automatic joint maps and convention-free canonical motion, checked with files this test
writes itself (its own BVH writer, not the project's save_bvh): every catalog rig written again
with other joint names and every joint frame turned by a constant random rotation (offsets and
local rotations adjusted so that world joint positions do not change) must give the same
canonical motion as the catalog's own file, with no YAML (the names match none)."""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from motionprior.cli.data import main as data_main
from motionprior.data import canonical
from motionprior.data.catalog import Catalog
from motionprior.data.io import load_motion
from motionprior.data.motion import Motion
from motionprior.data.retarget import native_fk, rig_for, to_canonical
from motionprior.data.rigs import auto_rig, load_rig, name_side, pinned_rig
from motionprior.ops.so3 import rotation_angle
from tests.samples import one_per_rig

FRAMES = 100


def write_bvh(path, motion: Motion, names: list[str], frames: np.ndarray, scale=100.0) -> None:
    """A BVH of `motion` (native) with joints renamed and joint j's frame turned by frames[j]:
    offsets o' = Qp^T o, local rotations L' = Qp^T L Q, end sites e' = Q^T e, so FK gives the
    same world positions. ZXY Euler channels (scipy), every joint's translation channels too
    where the motion animates them (Bandai)."""
    sk = motion.skeleton
    par = np.array(sk.parents)
    q = frames
    qp = np.where(par[:, None, None] >= 0, q[np.maximum(par, 0)], np.eye(3))
    qpt = np.swapaxes(qp, -1, -2)
    local = qpt[None] @ motion.local_rotations @ q[None]
    offsets = (qpt @ sk.offsets[..., None])[..., 0] * scale
    trans = None
    if motion.local_translations is not None:
        trans = (qpt[None] @ motion.local_translations[..., None])[..., 0] * scale
    kids = [[k for k in range(sk.num_joints) if par[k] == j] for j in range(sk.num_joints)]
    lines = ["HIERARCHY"]

    def joint(j: int, depth: int) -> None:
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if j == 0 else 'JOINT'} {names[j]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET " + " ".join(f"{x:.6f}" for x in offsets[j]))
        pos = j == 0 or trans is not None
        ch = (["Xposition", "Yposition", "Zposition"] if pos else []) + [
            "Zrotation",
            "Xrotation",
            "Yrotation",
        ]
        lines.append(f"{pad}  CHANNELS {len(ch)} " + " ".join(ch))
        for k in kids[j]:
            joint(k, depth + 1)
        if j in sk.end_sites:
            e = q[j].T @ sk.end_sites[j] * scale
            lines.extend([f"{pad}  End Site", f"{pad}  {{"])
            lines.extend([f"{pad}    OFFSET " + " ".join(f"{x:.6f}" for x in e), f"{pad}  }}"])
        lines.append(f"{pad}}}")

    joint(0, 0)
    T = motion.num_frames
    euler = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_euler("ZXY", degrees=True)
    euler = euler.reshape(T, sk.num_joints, 3)
    lines += ["MOTION", f"Frames: {T}", f"Frame Time: {1.0 / motion.fps:.8f}"]
    order = []  # channel values in hierarchy order (depth first, as written above)

    def visit(j: int) -> None:
        order.append(j)
        for k in kids[j]:
            visit(k)

    visit(0)
    for t in range(T):
        vals = []
        for j in order:
            if j == 0:
                vals += list(motion.root_positions[t] * scale)
            elif trans is not None:
                vals += list(trans[t, j])
            vals += list(euler[t, j])
        lines.append(" ".join(f"{v:.6f}" for v in vals))
    path.write_text("\n".join(lines) + "\n")


def renamed(names: list[str], rng: np.random.Generator, keep_side: bool) -> list[str]:
    """Meaningless names ("q7f3k2"); with keep_side, an L_/R_ prefix where the name had a side
    (rigs without toe joints, where left and right cannot be told from the pose)."""
    out = []
    for n in names:
        word = "q" + "".join(rng.choice(list("abcdefghjkmnpqrstuvwxyz0123456789"), 6))
        side = name_side(n) if keep_side else None
        out.append(f"{side.upper()}_{word}" if side else word)
    return out


def twin(tmp_path, data_dir, clip, names_of, seed: int):
    cat = Catalog.read(data_dir)
    native = cat.load(clip, retarget=False).slice(0, FRAMES)
    rng = np.random.default_rng(seed)
    names = names_of(native.skeleton.joint_names, rng)
    frames = Rotation.random(native.skeleton.num_joints, random_state=seed).as_matrix()
    path = tmp_path / f"{clip.skeleton}_{seed}.bvh"
    write_bvh(path, native, names, frames)
    return native, load_motion(path)


def max_joint_angle(a: Motion, b: Motion) -> np.ndarray:
    ang = np.degrees(rotation_angle(np.swapaxes(a.local_rotations, -1, -2) @ b.local_rotations))
    return ang.mean(axis=0)  # (22,) mean over frames, per joint


def test_automatic_map_is_every_pinned_rig(data_dir):
    """The YAMLs in conf/rig hold nothing the automatic map does not find (joints and ends)."""
    for clip in one_per_rig(data_dir):
        m = load_motion(data_dir / clip.path, asf=data_dir / clip.asf if clip.asf else None)
        pos, _ = native_fk(m.slice(0, 200))
        auto, pinned = auto_rig(m.skeleton, pos[::10]), load_rig(clip.skeleton)
        assert auto.joints == pinned.joints, clip.skeleton
        assert auto.ends == pinned.ends, clip.skeleton
        assert auto.up == pinned.up


@pytest.mark.parametrize("scheme", ["meaningless", "namespaced"])
def test_renamed_reframed_files_give_the_same_canonical_motion(tmp_path, data_dir, scheme):
    for k, clip in enumerate(one_per_rig(data_dir)):
        no_toes = clip.skeleton.startswith("neuron")
        if scheme == "meaningless":
            names_of = partial(lambda ns, rng, keep: renamed(ns, rng, keep), keep=no_toes)
        else:  # an exporter's namespace, its own case and separators
            names_of = partial(
                lambda ns, rng, tag: [f"{tag}:" + n.upper().replace("_", "-") for n in ns],
                tag=f"Take{k}",
            )
        native, other = twin(tmp_path, data_dir, clip, names_of, seed=10 + k)
        assert pinned_rig(other.skeleton) is None  # no YAML can match these names
        # the same world positions, other frames: the file's own rotations all differ
        pn, po = native_fk(native)[0], native_fk(other)[0]
        assert np.abs(pn - po).max() < 1e-4, clip.skeleton
        a = to_canonical(native, load_rig(clip.skeleton))
        b = to_canonical(other, rig_for(other))
        err = max_joint_angle(a, b)
        per_joint = dict(zip(canonical.JOINTS, err.round(3), strict=True))
        assert err.max() <= 1.0, (clip.skeleton, per_joint)
        assert np.abs(a.root_positions - b.root_positions).max() < 1e-4


def test_canonical_bvh_is_an_input(tmp_path, data_dir, capsys):
    """`motionprior-data canonical` writes a BVH that maps onto the canonical body by its names
    alone and retargets to (nearly) the same motion."""
    cat = Catalog.read(data_dir)
    clip = cat.select(skeleton="bandai-bvh").clips[0]
    out = tmp_path / "c.bvh"
    assert data_main(["canonical", str(data_dir / clip.path), "--out", str(out)]) == 0
    back = load_motion(out)
    assert back.skeleton.joint_names == canonical.JOINTS
    rig = rig_for(back)
    assert rig.joints == {c: c for c in canonical.JOINTS}
    again = to_canonical(back, rig)
    first = to_canonical(load_motion(data_dir / clip.path, units="cm"), load_rig(clip.skeleton))
    pa, pb = native_fk(again)[0], native_fk(first)[0]
    assert np.abs(pa - pb).max() < 1e-3  # the same joint positions (cm precision of the BVH)
    err = max_joint_angle(again, first)
    per_joint = dict(zip(canonical.JOINTS, err.round(2), strict=True))
    assert err.mean() < 1.0 and err.max() < 3.0, per_joint
    assert data_main(["rig", str(out)]) == 0
    printed = capsys.readouterr().out  # the automatic map, or conf/rig/canonical.yaml's pin
    assert "detected automatically" in printed or "name: canonical" in printed, printed


def test_rig_command_prints_a_yaml_that_pins(tmp_path, data_dir, capsys):
    import yaml

    from motionprior.data.rigs import rig_from_dict

    clip = one_per_rig(data_dir)[0]
    assert data_main(["rig", str(data_dir / clip.path)]) == 0
    text = capsys.readouterr().out
    rig = rig_from_dict(yaml.safe_load(text))
    assert rig.joints == load_rig(clip.skeleton).joints


@pytest.mark.parametrize(
    "name,side",
    [
        ("mixamorig:LeftUpLeg", "l"),
        ("mixamorig:RightHand", "r"),
        ("LeftUpperLeg", "l"),  # Unity humanoid, Xsens MVN
        ("UpperArm_R", "r"),  # Bandai
        ("CC_Base_L_Thigh", "l"),  # iClone / Character Creator
        ("lfemur", "l"),  # CMU ASF
        ("RFingers", "r"),  # cgspeed 2008
        ("LThigh", "l"),  # OptiTrack Motive
        ("Skeleton1_RShin", "r"),
        ("Bip01 L Thigh", "l"),
        ("RightInHandIndex", "r"),  # Perception Neuron
        ("Spine3", None),
        ("Hips", None),
        ("lowerback", None),
    ],
)
def test_name_sides(name, side):
    assert name_side(name) == side


def test_unmappable_skeleton_is_a_clear_error(data_dir):
    from motionprior.data.skeleton import Skeleton

    chain = Skeleton(["a", "b", "c"], [-1, 0, 1], np.array([[0, 0, 0], [0, 1, 0], [0, 1, 0.0]]))
    with pytest.raises(ValueError, match="cannot map skeleton .* conf/rig"):
        auto_rig(chain)
