"""Retargeting any humanoid rig onto the canonical body, by geometry.

A canonical joint's global frame is built from where the rig's joints are (world positions
from FK of the native motion), not from the rig's joint frames: in the canonical T-pose every
frame is the world's (canonical.py), and at frame t each joint's frame is the rotation that
takes its T-pose bone direction onto where its bone points, with the twist about the bone set
anatomically:

- pelvis: the hip line (r_hip -> l_hip) is +X, the lumbar direction (hips -> spine) is +Y;
- chest (spine2): the shoulder line is +X, the spine below is +Y, carried by the rig's chest
  joint (the neck and collars sit on it, so their positions stay exact);
- spine, spine1: their bone, twisted between the hip line (below) and the shoulder line;
- neck, collars: their bone, with no twist of their own (the minimal swing from the chest);
- shoulders, elbows, hips, knees: their bone, twisted so that the hinge (elbow, knee) flexes
  about the canonical axis: the flexion axis is upper x lower segment direction; as the limb
  straightens that axis vanishes and the rig's own mean hinge axis, carried by its upper
  segment, takes over (weights |n| and 1 - |n|: no threshold);
- head, wrists, ankles, toes (segments with no further joint to aim at): their bone where
  they have an end point, their twist from the rig's own joint orientation, offset once per
  clip so that on average it is the parent's frame swung onto the bone.

Constants taken from a clip (mean hinge axes, end-segment offsets) are frame-invariant: a rig
that expresses its joints in other frames, or names them otherwise, gives the same canonical
motion. local = parent_global^T @ global; canonical offsets are the subject's own bone vectors
in the parent's canonical frame (mean over frames), so positions follow the rig's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from motionprior.data import canonical
from motionprior.data.motion import Motion
from motionprior.data.rigs import Rig, detect_rig
from motionprior.data.skeleton import Skeleton
from motionprior.ops.kinematics import ForwardKinematics

_UP_TO_Y = {"y": np.eye(3), "z": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])}
_MIN_BONE = 0.01  # metres: shorter bones cannot give a direction (cgspeed's zero-length thorax)
_X, _Y = np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
_I = canonical.INDEX
_T = canonical.T_DIRECTIONS
LIMBS = (
    ("l_shoulder", "l_elbow"),
    ("r_shoulder", "r_elbow"),
    ("l_hip", "l_knee"),
    ("r_hip", "r_knee"),
)


@dataclass
class TPose:
    """One native skeleton's map onto the canonical body and the constants of its clip."""

    rig: Rig
    native_index: dict[str, int]  # canonical joint -> native joint it follows (mapped joints)
    world: np.ndarray  # (3, 3) W: the rig's world axes -> Y up
    skeleton: Skeleton  # the canonical skeleton with this subject's bone lengths
    frames: dict[str, np.ndarray] = field(default_factory=dict)  # joint -> (3, 3) native->canon
    hinges: dict[str, np.ndarray] = field(default_factory=dict)  # limb -> (3,) axis, native
    back: np.ndarray | None = None  # (22, 3, 3) K: native global ~ canonical global @ K
    native_rest: np.ndarray | None = None  # (J, 3, 3) mean native local rotations


# --- small batched rotation helpers (..., 3) / (..., 3, 3) ------------------------------


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _basis(p: np.ndarray, s: np.ndarray) -> np.ndarray:
    p = _unit(p)
    s = _unit(s - np.sum(s * p, -1, keepdims=True) * p)
    return np.stack([p, s, np.cross(p, s)], axis=-1)


def _frame(u: np.ndarray, v: np.ndarray, u_to: np.ndarray, v_to: np.ndarray) -> np.ndarray:
    """Rotations taking the canonical pair (u_to exact, v_to near) onto (u, v): (T, 3, 3)."""
    b = _basis(np.broadcast_to(u_to, u.shape), np.broadcast_to(v_to, u.shape))
    return _basis(u, v) @ np.swapaxes(b, -1, -2)


def _swing(g: np.ndarray, t_dir: np.ndarray, d: np.ndarray) -> np.ndarray:
    """g turned by the minimal rotation taking g @ t_dir onto d (twist-free relative to g)."""
    a, b = _unit(g @ t_dir), _unit(d)
    v, c = np.cross(a, b), np.sum(a * b, -1)
    k = np.zeros(a.shape + (3,))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    k = k - np.swapaxes(k, -1, -2)
    s = np.eye(3) + k + (k @ k) / np.maximum(1 + c, 1e-9)[..., None, None]
    return s @ g


def _mean_rotation(m: np.ndarray) -> np.ndarray:
    """The rotation nearest a sum of rotations (chordal mean): (..., 3, 3) -> (3, 3)."""
    u, _, vt = np.linalg.svd(m.reshape(-1, 3, 3).sum(0))
    return u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt


def _halfway(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ (half the rotation from a to b), batched."""
    from scipy.spatial.transform import Rotation

    rel = Rotation.from_matrix((np.swapaxes(a, -1, -2) @ b).reshape(-1, 3, 3)).as_rotvec()
    return a @ Rotation.from_rotvec(0.5 * rel).as_matrix().reshape(a.shape)


# --- the retarget -----------------------------------------------------------------------


def native_fk(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """World joint positions (T, J, 3) and rotations (T, J, 3, 3) of a native motion."""
    lt = None if motion.local_translations is None else torch.as_tensor(motion.local_translations)
    pos, rot = ForwardKinematics(motion.skeleton)(
        torch.as_tensor(motion.root_positions), torch.as_tensor(motion.local_rotations), lt
    )
    return pos.numpy(), rot.numpy()


def rig_for(motion: Motion) -> Rig:
    """The rig of a native motion: a pinned YAML, else the automatic map from its pose."""
    pos, _ = native_fk(motion.slice(0, min(motion.num_frames, 600)))
    return detect_rig(motion.skeleton, pos[:: max(1, len(pos) // 60)])


class _Geometry:
    """Canonical joint points, end points and native rotations of one motion, Y up."""

    def __init__(self, rig: Rig, motion: Motion):
        w = _UP_TO_Y[rig.up]
        pos, rot = native_fk(motion)
        self.pos, self.rot = pos @ w.T, w @ rot
        self.rig, self.sk, self.T = rig, motion.skeleton, motion.num_frames
        self.idx = {c: self.sk.index(rig.native(c)) for c in canonical.JOINTS if rig.native(c)}
        self.P = {}
        for c in canonical.JOINTS:
            spec = rig.joints[c]
            if isinstance(spec, str):
                self.P[c] = self.pos[:, self.idx[c]]
            elif "at" in spec:
                self.P[c] = self.point(spec["at"])
        for c, spec in rig.joints.items():
            if isinstance(spec, dict) and "between" in spec:
                self.P[c] = self.P[spec["between"][1]]  # placed at the child (see module doc)
        self.E = {c: self.point(s) for c, s in rig.ends.items() if isinstance(s, str)}

    def point(self, spec: str) -> np.ndarray:
        end = spec.endswith(":end")  # joint names may hold ':' themselves (namespaces)
        name = spec[:-4] if end else spec
        j = self.sk.index(name)
        if not end:
            return self.pos[:, j]
        if j not in self.sk.end_sites:
            raise KeyError(f"rig {self.rig.name}: joint {name!r} has no end site")
        return self.pos[:, j] + self.rot[:, j] @ self.sk.end_sites[j]

    def usable(self, d: np.ndarray) -> bool:
        return bool(np.median(np.linalg.norm(d, axis=-1)) > _MIN_BONE)

    def aim(self, c: str) -> np.ndarray | None:
        """(T, 3) from joint c to the first point down its primary chain far enough away."""
        child = canonical.PRIMARY_CHILD[c]
        while child is not None:
            d = self.P[child] - self.P[c]
            if self.usable(d):
                return d
            child = canonical.PRIMARY_CHILD[child]
        if c in self.E and self.usable(self.E[c] - self.P[c]):
            return self.E[c] - self.P[c]
        return None


def _solve(geo: _Geometry, frames: dict, hinges: dict) -> dict[str, np.ndarray]:
    """Global canonical frames {joint: (T, 3, 3)}; missing constants are taken from `geo` and
    stored into `frames` / `hinges`."""
    G: dict[str, np.ndarray] = {}
    P, rig = geo.P, geo.rig

    def rigid(c: str, ref: np.ndarray) -> np.ndarray:
        """The rig's joint c, offset by a constant so that on average it is `ref`."""
        if c not in geo.idx:
            return ref
        r = geo.rot[:, geo.idx[c]]
        if c not in frames:
            frames[c] = _mean_rotation(np.swapaxes(r, -1, -2) @ ref)
        return r @ frames[c]

    def swung(c: str, parent: str) -> np.ndarray:
        d = geo.aim(c)
        return G[parent] if d is None else _swing(G[parent], _T[_I[c]], d)

    mid = 0.5 * (P["l_hip"] + P["r_hip"])
    lumbar = next(
        (P[s] - mid for s in ("spine", "spine1", "spine2", "neck") if geo.usable(P[s] - mid)),
        None,
    )
    if lumbar is None:
        raise ValueError(f"rig {rig.name}: the spine does not rise above the hips")
    G["pelvis"] = _frame(P["l_hip"] - P["r_hip"], lumbar, _X, _Y)
    below = P["spine2"] - P["spine1"]
    if not geo.usable(below) or not isinstance(rig.joints["spine1"], str):
        below = P["spine2"] - P["spine"]
    shoulders = P["l_shoulder"] - P["r_shoulder"]
    G["spine2"] = rigid("spine2", _frame(shoulders, below, _X, _Y))
    x_pelvis, x_chest = G["pelvis"][..., 0], G["spine2"][..., 0]
    for c, w in (("spine", 1 / 3), ("spine1", 2 / 3)):
        if not isinstance(rig.joints[c], str) or geo.aim(c) is None:
            continue
        G[c] = _frame(geo.aim(c), (1 - w) * x_pelvis + w * x_chest, _Y, _X)
    between = {
        c: s["between"] for c, s in rig.joints.items() if isinstance(s, dict) and "between" in s
    }
    if "spine1" not in between and not geo.usable(P["spine2"] - P["spine1"]):
        between["spine1"] = ("spine", "spine2")  # sits on the chest (a canonical BVH of such a rig)
    for c, (a, b) in between.items():  # a joint the rig lacks takes half of the bend
        G[c] = _halfway(G[a], G[b])
    for c in ("spine", "spine1"):
        G.setdefault(c, G["pelvis"] if c == "spine" else G["spine"])
    G["neck"] = swung("neck", "spine2")
    G["head"] = rigid("head", swung("head", "neck"))
    for s in "lr":
        G[f"{s}_collar"] = swung(f"{s}_collar", "spine2")
    for upper, hinge in LIMBS:
        a, b = geo.aim(upper), geo.aim(hinge)
        if a is None or b is None or upper not in geo.idx:
            raise ValueError(f"rig {rig.name}: {upper} and {hinge} need bones to point along")
        n = np.cross(_unit(a), _unit(b))  # flexion axis, |n| = sin(flexion)
        r = geo.rot[:, geo.idx[upper]]
        if upper not in hinges:
            hinges[upper] = _unit((np.swapaxes(r, -1, -2) @ n[..., None])[..., 0].sum(0))
        f = r @ hinges[upper]
        v = n + (1 - np.linalg.norm(n, axis=-1, keepdims=True)) * f
        h = np.asarray(canonical.HINGES[upper][1])
        G[upper], G[hinge] = _frame(a, v, _T[_I[upper]], h), _frame(b, v, _T[_I[hinge]], h)
    for s in "lr":
        G[f"{s}_wrist"] = rigid(f"{s}_wrist", swung(f"{s}_wrist", f"{s}_elbow"))
        G[f"{s}_ankle"] = rigid(f"{s}_ankle", swung(f"{s}_ankle", f"{s}_knee"))
        toe = f"{s}_toe"
        G[toe] = rigid(toe, swung(toe, f"{s}_ankle")) if toe in geo.idx else G[f"{s}_ankle"]
    return G


def _already_canonical(motion: Motion, rig: Rig) -> tuple[TPose, Motion]:
    """A motion on the canonical body itself (its joint names and tree, Y up: what save_bvh
    writes for reconstruction.bvh): read as it is, so the file reads back as what it is."""
    eye = np.broadcast_to(np.eye(3), (len(canonical.JOINTS), 3, 3)).copy()
    rest = np.stack([_mean_rotation(r) for r in np.swapaxes(motion.local_rotations, 0, 1)])
    index = {c: i for i, c in enumerate(canonical.JOINTS)}
    tpose = TPose(rig, index, np.eye(3), motion.skeleton, {}, {}, eye, rest)
    return tpose, motion


def _retarget(motion: Motion, rig: Rig, tpose: TPose | None) -> tuple[TPose, Motion]:
    skel = motion.skeleton
    if (
        list(skel.joint_names) == canonical.JOINTS
        and list(skel.parents) == canonical.PARENTS
        and rig.up == "y"
    ):
        return _already_canonical(motion, rig)
    geo = _Geometry(rig, motion)
    frames = {} if tpose is None else tpose.frames
    hinges = {} if tpose is None else tpose.hinges
    G = _solve(geo, frames, hinges)
    glob = np.stack([G[c] for c in canonical.JOINTS], axis=1)  # (T, 22, 3, 3)
    parents = np.array(canonical.PARENTS)
    local = glob.copy()
    local[:, 1:] = np.swapaxes(glob[:, parents[1:]], -1, -2) @ glob[:, 1:]
    if tpose is None:
        offsets = np.zeros((len(canonical.JOINTS), 3))
        for i, c in enumerate(canonical.JOINTS[1:], start=1):
            p = canonical.JOINTS[parents[i]]
            d = (np.swapaxes(G[p], -1, -2) @ (geo.P[c] - geo.P[p])[..., None])[..., 0]
            offsets[i] = d.mean(0)
        ends = {}
        for c in canonical.END_JOINTS:
            spec, i = rig.ends.get(c), _I[c]
            if isinstance(spec, str):
                d = (np.swapaxes(G[c], -1, -2) @ (geo.E[c] - geo.P[c])[..., None])[..., 0]
                ends[i] = d.mean(0)
            elif isinstance(spec, dict) and "extend" in spec:
                ends[i] = spec["extend"] * offsets[i]
        skel = Skeleton(
            list(canonical.JOINTS), list(canonical.PARENTS), offsets, None, ends, "canonical"
        )
        back = np.broadcast_to(np.eye(3), glob.shape[1:]).copy()
        for c, n in geo.idx.items():
            back[_I[c]] = _mean_rotation(np.swapaxes(G[c], -1, -2) @ geo.rot[:, n])
        tpose = TPose(
            rig,
            geo.idx,
            _UP_TO_Y[rig.up],
            skel,
            frames,
            hinges,
            back,
            np.stack([_mean_rotation(r) for r in np.swapaxes(motion.local_rotations, 0, 1)]),
        )
    root = geo.P["pelvis"]
    return tpose, Motion(motion.name, motion.fps, tpose.skeleton, root, local)


def build_tpose(rig: Rig | None, motion: Motion) -> TPose:
    """The canonical body of `motion`'s skeleton (joint map, bone lengths, clip constants)."""
    return _retarget(motion, rig or rig_for(motion), None)[0]


def to_canonical(motion: Motion, rig: Rig | None = None, tpose: TPose | None = None) -> Motion:
    """Retarget `motion` onto the canonical body (rig: pinned YAML or automatic if omitted;
    tpose: constants from another clip of the same skeleton, default from this one)."""
    if tpose is not None:
        return _retarget(motion, tpose.rig, tpose)[1]
    return _retarget(motion, rig or rig_for(motion), None)[1]


def hinge_axes(motions: list[Motion], min_angle_deg: float = 20.0) -> dict[str, np.ndarray]:
    """Mean flexion axis of each canonical hinge (elbows, knees) over canonical motions: the
    principal direction of its rotation vectors over frames flexed more than
    `min_angle_deg` (a measurement for tests and reports, not used by the retarget)."""
    from scipy.spatial.transform import Rotation

    out = {}
    for hinge, _ in canonical.HINGES.values():
        rv = np.concatenate(
            [Rotation.from_matrix(m.local_rotations[:, _I[hinge]]).as_rotvec() for m in motions]
        )
        rv = rv[np.linalg.norm(rv, axis=1) > np.deg2rad(min_angle_deg)]
        if len(rv) < 10:
            continue
        axis = np.linalg.svd(rv, full_matrices=False)[2][0]
        out[hinge] = axis * np.sign(axis @ rv.mean(axis=0))
    return out


def from_canonical(motion: Motion, tpose: TPose, native: Skeleton) -> Motion:
    """The inverse retarget: a canonical motion on the native skeleton `tpose` was built from.

    Joints the canonical body follows take their canonical orientation through the clip's
    mean offset (G_native = W^T G_can K); the others keep their mean local rotation of that
    clip. The root is placed so that the native pelvis lands on the canonical root.
    """
    w = tpose.world
    T = motion.num_frames
    parents = native.parents
    follows = {n: _I[c] for c, n in tpose.native_index.items()}
    _, glob_can = ForwardKinematics(motion.skeleton)(
        torch.as_tensor(motion.root_positions), torch.as_tensor(motion.local_rotations)
    )
    glob_can = glob_can.numpy()
    rest = tpose.native_rest
    if rest is None or len(rest) != native.num_joints:
        rest = np.broadcast_to(np.eye(3), (native.num_joints, 3, 3))
    glob = np.empty((T, native.num_joints, 3, 3))
    local = np.empty_like(glob)
    for n in range(native.num_joints):
        p = parents[n]
        if n in follows:
            i = follows[n]
            glob[:, n] = w.T @ glob_can[:, i] @ tpose.back[i]
            local[:, n] = glob[:, n] if p < 0 else np.swapaxes(glob[:, p], -1, -2) @ glob[:, n]
        else:
            local[:, n] = rest[n]
            glob[:, n] = local[:, n] if p < 0 else glob[:, p] @ local[:, n]
    fk = ForwardKinematics(native)
    pos0, _ = fk(torch.zeros(T, 3, dtype=torch.float64), torch.as_tensor(local))
    pelvis = tpose.native_index["pelvis"]
    root = motion.root_positions @ w - pos0.numpy()[:, pelvis]  # (x @ w == w.T x per row)
    return Motion(motion.name, motion.fps, native, root, local)
