"""Retargeting any rig onto the canonical body, with rest-pose normalisation.

For a rig we first build its *T-pose*: start from its rest pose (the bind pose, or a pose
taken from its own data) and, top-down, swing each bone that the canonical body follows onto
the canonical T-pose direction (the pelvis and chest by two directions, up and left, which
also fixes the facing). With G_T the global rotation of a native joint in that T-pose and
G(t) its global rotation at frame t, the canonical joint takes

    R_can(t) = W G(t) G_T^T W^T          (W: the rig's world axes -> Y up)

so R_can is the identity exactly when the segment is as in the T-pose: the same physical
posture gives the same canonical rotations whatever the rig's rest pose or joint frames.
Canonical offsets are the T-pose bone vectors, so bone lengths stay the subject's own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from motionprior.data import canonical
from motionprior.data.motion import Motion
from motionprior.data.rigs import Rig, detect_rig, rest_rotations
from motionprior.data.skeleton import Skeleton
from motionprior.ops.kinematics import ForwardKinematics
from motionprior.ops.so3 import frame_alignment, minimal_rotation, rotation_angle

_UP_TO_Y = {"y": np.eye(3), "z": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])}
_MIN_BONE = 0.01  # metres: shorter bones cannot give a direction (cgspeed's zero-length thorax)


@dataclass
class TPose:
    """A rig's T-pose: the native global rotations the canonical joints are measured from."""

    rig: Rig
    native_index: dict[str, int]  # canonical joint -> native joint it follows (mapped joints only)
    native_global: np.ndarray  # (22, 3, 3) G_T per canonical joint (identity where static)
    world: np.ndarray  # (3, 3) W
    skeleton: Skeleton  # the canonical skeleton with this subject's bone lengths


def _fk_single(skeleton: Skeleton, local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pos, rot = ForwardKinematics(skeleton)(
        torch.zeros(3, dtype=torch.float64), torch.as_tensor(local)
    )
    return pos.numpy(), rot.numpy()


def build_tpose(rig: Rig, skeleton: Skeleton) -> TPose:
    """Normalise the rig's rest pose to the canonical T-pose (see module docstring).

    Each followed joint is swung from *its own* rest frame onto its canonical direction,
    independently of its parents' swings: the result does not depend on the order of swings,
    and a segment's twist comes only from its own rest orientation. Bone vectors below a joint
    turn with that joint's swing, so lengths are kept.
    """
    world = _UP_TO_Y[rig.up]
    pos, rot = _fk_single(skeleton, rest_rotations(rig, skeleton))
    pos, rot = pos @ world.T, world @ rot  # rest pose in canonical world axes (Y up)
    tol = np.deg2rad(rig.tolerance_deg)
    idx = {c: skeleton.index(rig.native(c)) for c in canonical.JOINTS if rig.native(c) is not None}

    def rest_point(spec: str) -> np.ndarray:
        name, _, end = spec.partition(":")
        j = skeleton.index(name)
        if not end:
            return pos[j]
        if j not in skeleton.end_sites:
            raise KeyError(f"rig {rig.name}: joint {name!r} has no end site")
        return pos[j] + rot[j] @ skeleton.end_sites[j]

    def canonical_point(c: str) -> np.ndarray | None:
        spec = rig.joints[c]
        if isinstance(spec, str):
            return pos[idx[c]]
        return rest_point(spec["at"]) if "at" in spec else None

    def aim_point(c: str) -> np.ndarray | None:
        """Where joint c's bone points: its first usable descendant on the primary chain."""
        origin = pos[idx[c]]
        child = canonical.PRIMARY_CHILD[c]
        while child is not None:
            q = canonical_point(child)
            if q is not None and np.linalg.norm(q - origin) > _MIN_BONE:
                return q
            child = canonical.PRIMARY_CHILD[child]
        end = rig.ends.get(c)
        if isinstance(end, str):
            q = rest_point(end)
            if np.linalg.norm(q - origin) > _MIN_BONE:
                return q
        return None

    # swing[c]: the rotation taking joint c's rest frame (and the bones it carries) to T
    swing = {c: np.eye(3) for c in canonical.JOINTS}
    for c in idx:
        target = aim_point(c)
        if target is None:
            continue  # a tip without a usable end site keeps its rest frame
        bone = target - pos[idx[c]]
        want = canonical.T_DIRECTIONS[canonical.INDEX[c]]
        if c in canonical.SECONDARY:
            a, b = (canonical_point(x) for x in canonical.SECONDARY[c])
            s = frame_alignment(bone, a - b, want, np.array([1.0, 0, 0]))
        elif c in canonical.YAW_ONLY:
            # feet keep the rig's own flat-foot pitch; only their heading is set to forward
            u = bone / np.linalg.norm(bone)
            s = minimal_rotation(u, np.array([0.0, u[1], np.hypot(u[0], u[2])]))
        else:
            s = minimal_rotation(bone, want)
        if rotation_angle(s) > tol:
            swing[c] = s
    for limb, degrees in rig.twist.items():
        # Anatomical twist of a limb and its hinge about the limb's own (straight) axis: no
        # position moves, only the frames in which the elbow or knee hinge is measured.
        q = Rotation.from_rotvec(
            np.deg2rad(degrees) * canonical.T_DIRECTIONS[canonical.INDEX[limb]]
        )
        hinge = canonical.HINGES[limb][0]
        for c in (limb, hinge):
            swing[c] = q.as_matrix() @ swing[c]

    native_global = np.broadcast_to(np.eye(3), (len(canonical.JOINTS), 3, 3)).copy()
    for c, n in idx.items():
        native_global[canonical.INDEX[c]] = world.T @ swing[c] @ rot[n]  # back in rig axes
    # T-pose offsets: rest bone vectors turned by the swing of the joint that carries them
    offsets = np.zeros((len(canonical.JOINTS), 3))
    for i, c in enumerate(canonical.JOINTS):
        p = canonical.PARENTS[i]
        here = canonical_point(c)
        there = canonical_point(canonical.JOINTS[p]) if p >= 0 else None
        if here is not None and there is not None:
            offsets[i] = swing[canonical.JOINTS[p]] @ (here - there)
    for c, spec in rig.joints.items():  # joints the rig lacks between its parent and child
        if not (isinstance(spec, dict) and "between" in spec):
            continue
        a, b = spec["between"]
        i, ib = canonical.INDEX[c], canonical.INDEX[b]
        if canonical.PARENTS[i] != canonical.INDEX[a] or canonical.PARENTS[ib] != i:
            raise ValueError(
                f"rig {rig.name}: 'between' joint {c} must sit between parent and child"
            )
        # placed at the child (zero-length second segment): it takes half of the bend (see
        # to_canonical) and the child still sits exactly where the rig puts it
        offsets[i] = swing[a] @ (canonical_point(b) - canonical_point(a))
        offsets[ib] = 0.0
    ends = {}
    for c in canonical.END_JOINTS:
        spec, i = rig.ends.get(c), canonical.INDEX[c]
        if isinstance(spec, str):
            ends[i] = swing[c] @ (rest_point(spec) - canonical_point(c))
        elif isinstance(spec, dict) and "extend" in spec:
            ends[i] = spec["extend"] * offsets[i]
    skel = Skeleton(
        list(canonical.JOINTS), list(canonical.PARENTS), offsets, None, ends, "canonical"
    )
    return TPose(rig, idx, native_global, world, skel)


def to_canonical(motion: Motion, rig: Rig | None = None, tpose: TPose | None = None) -> Motion:
    """Retarget `motion` onto the canonical body (rig detected from joint names if omitted)."""
    if tpose is None:
        tpose = build_tpose(rig or detect_rig(motion.skeleton), motion.skeleton)
    fk = ForwardKinematics(motion.skeleton)
    lt = None if motion.local_translations is None else torch.as_tensor(motion.local_translations)
    pos, rot = fk(
        torch.as_tensor(motion.root_positions), torch.as_tensor(motion.local_rotations), lt
    )
    pos, rot = pos.numpy(), rot.numpy()
    w = tpose.world
    T, C = motion.num_frames, len(canonical.JOINTS)
    glob = np.empty((T, C, 3, 3))
    for i, c in enumerate(canonical.JOINTS):
        if c in tpose.native_index:
            glob[:, i] = w @ rot[:, tpose.native_index[c]] @ tpose.native_global[i].T @ w.T
        else:
            glob[:, i] = glob[:, canonical.PARENTS[i]]
    for c, spec in tpose.rig.joints.items():
        # A joint the rig lacks between two it has (Bandai's and Boxing's middle spine) takes
        # half of the bend between them, as a real spine spreads it over its joints; it sits at
        # the child's position, so positions are the rig's own.
        if isinstance(spec, dict) and "between" in spec:
            ia, ib = canonical.INDEX[spec["between"][0]], canonical.INDEX[spec["between"][1]]
            bend = Rotation.from_matrix(np.swapaxes(glob[:, ia], -1, -2) @ glob[:, ib]).as_rotvec()
            glob[:, canonical.INDEX[c]] = glob[:, ia] @ Rotation.from_rotvec(0.5 * bend).as_matrix()
    parents = np.array(canonical.PARENTS)
    local = glob.copy()
    local[:, 1:] = np.swapaxes(glob[:, parents[1:]], -1, -2) @ glob[:, 1:]
    root = pos[:, tpose.native_index["pelvis"]] @ w.T
    return Motion(motion.name, motion.fps, tpose.skeleton, root, local)


def hinge_axes(motions: list[Motion], min_angle_deg: float = 20.0) -> dict[str, np.ndarray]:
    """Mean flexion axis of each canonical hinge (elbows, knees) over canonical motions.

    The axis is the principal direction of the hinge's rotation vectors over frames flexed by
    more than `min_angle_deg`, signed to agree with their mean. Returns hinge -> (3,) unit axis.
    """
    out = {}
    for hinge, _ in canonical.HINGES.values():
        rv = np.concatenate(
            [
                Rotation.from_matrix(m.local_rotations[:, canonical.INDEX[hinge]]).as_rotvec()
                for m in motions
            ]
        )
        rv = rv[np.linalg.norm(rv, axis=1) > np.deg2rad(min_angle_deg)]
        if len(rv) < 10:
            continue
        axis = np.linalg.svd(rv, full_matrices=False)[2][0]
        out[hinge] = axis * np.sign(axis @ rv.mean(axis=0))
    return out


def calibrate_twist(clips: list[tuple[Rig, Motion]]) -> dict[str, float]:
    """Twist angles (degrees) per limb that put each hinge's flexion axis on the canonical one.

    `clips` are native motions with their rigs (one rig, or a family of rigs of one skeleton
    that should share the values); the result is what `rig.twist` should hold.
    """
    from dataclasses import replace

    canon = [to_canonical(m, replace(rig, twist={})) for rig, m in clips]
    axes = hinge_axes(canon)
    twist = {}
    for limb, (hinge, want) in canonical.HINGES.items():
        if hinge not in axes:
            continue
        d = canonical.T_DIRECTIONS[canonical.INDEX[limb]]
        a = axes[hinge] - (axes[hinge] @ d) * d  # the part of the axis a twist about d can move
        h = np.asarray(want)
        twist[limb] = round(float(np.degrees(np.arctan2(d @ np.cross(a, h), a @ h))), 2)
    return twist


def from_canonical(motion: Motion, tpose: TPose, native: Skeleton) -> Motion:
    """The inverse retarget: a canonical motion on the native skeleton `tpose` was built from.

    Joints the canonical body follows take their canonical orientation back through the
    T-pose (G = W^T R_can W G_T); the others keep their rest rotation. The root is placed so
    that the native pelvis lands on the canonical root.
    """
    w = tpose.world
    T = motion.num_frames
    rest = rest_rotations(tpose.rig, native)
    parents = native.parents
    follows = {n: canonical.INDEX[c] for c, n in tpose.native_index.items()}
    fk_can = ForwardKinematics(motion.skeleton)
    _, glob_can = fk_can(
        torch.as_tensor(motion.root_positions), torch.as_tensor(motion.local_rotations)
    )
    glob_can = glob_can.numpy()
    glob = np.empty((T, native.num_joints, 3, 3))
    local = np.empty_like(glob)
    for n in range(native.num_joints):
        p = parents[n]
        if n in follows:
            i = follows[n]
            glob[:, n] = w.T @ glob_can[:, i] @ w @ tpose.native_global[i]
            local[:, n] = glob[:, n] if p < 0 else np.swapaxes(glob[:, p], -1, -2) @ glob[:, n]
        else:
            local[:, n] = rest[n]
            glob[:, n] = local[:, n] if p < 0 else glob[:, p] @ local[:, n]
    fk = ForwardKinematics(native)
    pos0, _ = fk(torch.zeros(T, 3, dtype=torch.float64), torch.as_tensor(local))
    pelvis = tpose.native_index["pelvis"]
    root = motion.root_positions @ w - pos0.numpy()[:, pelvis]  # (x @ w == w.T x per row)
    return Motion(motion.name, motion.fps, native, root, local)
