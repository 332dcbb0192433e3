"""Joint maps onto the canonical body: found automatically, or pinned in conf/rig/*.yaml.

A humanoid skeleton is mapped by its topology, not by a table of names: the pelvis is where
the tree splits into the upper body (the branch with most bone length) and two legs; the
chest is where the spine splits into the neck and two arms; each limb is the chain that
follows, at every joint, the child carrying most bone length (so twist, share and finger
side-bones are passed over). Within a chain the joints are picked by position (arm: collar,
shoulder, elbow, wrist; leg: the two long bones are thigh and shin), names only break ties
that topology cannot (which neck joint is the head) and tell left from right when they say
so (any of Left/L/_l/.L conventions, after namespaces and prefixes are stripped); otherwise
left is decided from the pose (the side of +X = up x forward, forward from the feet).
A YAML in conf/rig (matched by its `detect` joint names) overrides the automatic map;
`motionprior-data rig FILE` prints the detected map as such a YAML.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np
import yaml

from motionprior.data import canonical
from motionprior.data.paths import config_dir
from motionprior.data.skeleton import Skeleton


@dataclass(frozen=True)
class Rig:
    """How one skeleton maps onto the canonical body (positions only: no frames, no numbers).

    joints: canonical joint -> native joint name, or {"between": [a, b]} (a joint the rig lacks
            between canonical joints a and b: placed at b, it takes half of the bend from a to
            b), or {"at": "N:end"} (placed at a native point, never rotates).
    ends:   canonical end joint -> native point ("Joint" or "Joint:end") or {"extend": f}.
    units:  file units ("auto": guessed from the body's size), up: "y" or "z".
    """

    name: str
    units: str
    up: str
    detect: tuple[str, ...]
    joints: dict
    ends: dict = field(default_factory=dict)

    def native(self, joint: str) -> str | None:
        """The native joint a canonical joint follows, or None if it is static."""
        spec = self.joints[joint]
        return spec if isinstance(spec, str) else None

    def to_yaml(self) -> str:
        """This map as a conf/rig/<name>.yaml (pin it there to override detection)."""
        body = {
            "name": self.name,
            "units": self.units,
            "up": self.up,
            "detect": list(self.detect),
            "joints": {c: self.joints[c] for c in canonical.JOINTS},
            "ends": dict(self.ends),
        }
        return yaml.safe_dump(body, sort_keys=False, default_flow_style=None, width=100)


def rig_dir() -> Path:
    return config_dir() / "rig"


def rig_from_dict(cfg: dict, where: str = "rig") -> Rig:
    missing = [j for j in canonical.JOINTS if j not in (cfg.get("joints") or {})]
    if missing:
        raise ValueError(f"{where}: joint map lacks canonical joints {missing}")
    return Rig(
        name=str(cfg["name"]),
        units=str(cfg.get("units", "auto")),
        up=str(cfg.get("up", "y")),
        detect=tuple(cfg.get("detect", ())),
        joints=dict(cfg["joints"]),
        ends=dict(cfg.get("ends") or {}),
    )


@cache
def load_rig(name: str) -> Rig:
    path = rig_dir() / f"{name}.yaml"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in rig_dir().glob("*.yaml")))
        raise KeyError(f"unknown rig {name!r}; known rigs: {known}")
    return rig_from_dict(yaml.safe_load(path.read_text()), str(path))


def all_rigs() -> list[Rig]:
    return [load_rig(p.stem) for p in sorted(rig_dir().glob("*.yaml"))]


def pinned_rig(skeleton: Skeleton) -> Rig | None:
    """The conf/rig YAML whose `detect` joints all exist in `skeleton` and whose joint map
    resolves (most `detect` names wins: 60-ref over 59), or None."""
    names = set(skeleton.joint_names)
    best: Rig | None = None
    for rig in all_rigs():
        if not rig.detect or not set(rig.detect) <= names:
            continue
        if any(rig.native(j) is not None and rig.native(j) not in names for j in canonical.JOINTS):
            continue
        if best is None or len(rig.detect) > len(best.detect):
            best = rig
    return best


def detect_rig(skeleton: Skeleton, positions: np.ndarray | None = None) -> Rig:
    """A pinned YAML rig if one matches, else the automatic map (`auto_rig`)."""
    return pinned_rig(skeleton) or auto_rig(skeleton, positions)


# --- names -------------------------------------------------------------------------------

_HELPER = re.compile(r"twist|share|roll|helper|nub|adjust|_end$|end$|_end_|breast|jiggle")


def name_tokens(name: str) -> list[str]:
    """Lower-case word tokens of a joint name, namespace and separators removed
    ("mixamorig:LeftUpLeg" -> [left, up, leg]; "CC_Base_L_Thigh" -> [cc, base, l, thigh])."""
    name = re.split(r"[:|]", name)[-1]
    name = re.sub(r"([a-z0-9])([A-Z])", r"\1 \2", name)
    name = re.sub(r"([A-Z]+)([A-Z][a-z])", r"\1 \2", name)
    return [t for t in re.split(r"[\s_\-\.]+", name.lower()) if t]


# a leading l/r glued to a body word (CMU ASF "lfemur", OptiTrack "LThigh", 3ds Max "LFingers")
_GLUED = re.compile(
    r"^([lr])(hip|femur|tibia|foot|toe|toes|clavicle|humerus|radius|wrist|hand|finger|fingers|"
    r"thumb|thigh|shin|shldr|shoulder|uarm|farm|arm|forearm|leg|upleg|knee|ankle|collar|elbow|"
    r"calf|upperarm|lowerarm|upperleg|lowerleg|ball)"
)


def name_side(name: str) -> str | None:
    """ "l", "r" or None from a joint name (Left/Right words, L/R tokens, lfemur-style)."""
    toks = name_tokens(name)
    sides = set()
    for t in toks:
        if t in ("left", "l", "lft"):
            sides.add("l")
        elif t in ("right", "r", "rt", "rgt"):
            sides.add("r")
        elif t.startswith("left"):
            sides.add("l")
        elif t.startswith("right"):
            sides.add("r")
        elif m := _GLUED.match(t):
            sides.add(m.group(1))
    return sides.pop() if len(sides) == 1 else None


def _helper_name(name: str) -> bool:
    return bool(_HELPER.search("_".join(name_tokens(name))))


# --- topology -----------------------------------------------------------------------------


class _Tree:
    def __init__(self, skeleton: Skeleton):
        self.s = skeleton
        n = skeleton.num_joints
        self.kids: list[list[int]] = [[] for _ in range(n)]
        for j, p in enumerate(skeleton.parents):
            if p >= 0:
                self.kids[p].append(j)
        self.blen = np.linalg.norm(skeleton.offsets, axis=1)
        # helper bones (twist, share, end-of-chain markers): named so, with only such below
        self.helper = np.zeros(n, dtype=bool)
        for j in reversed(range(n)):
            self.helper[j] = _helper_name(skeleton.joint_names[j]) and all(
                self.helper[k] for k in self.kids[j]
            )
        self.size = np.zeros(n)  # bone length carried below (and including) each joint
        for j in reversed(range(n)):
            end = skeleton.end_sites.get(j)
            self.size[j] = self.blen[j] + (0.0 if end is None else float(np.linalg.norm(end)))
            self.size[j] += sum(self.size[k] for k in self.kids[j])

    def major(self, j: int, rel: float = 0.15) -> list[int]:
        """Children of j carrying at least `rel` of its largest child's length (helpers out)."""
        kids = [k for k in self.kids[j] if not self.helper[k]]
        if not kids:
            return []
        top = max(self.size[k] for k in kids)
        return [k for k in kids if self.size[k] >= rel * top and self.size[k] > 0]

    def chain(self, j: int) -> list[int]:
        """j, then at every step the child carrying most bone length."""
        out = [j]
        while kids := [k for k in self.kids[j] if not self.helper[k]]:
            j = max(kids, key=lambda k: self.size[k])
            out.append(j)
        return out


class RigDetectionError(ValueError):
    pass


def _fail(skeleton: Skeleton, why: str) -> RigDetectionError:
    return RigDetectionError(
        f"cannot map skeleton with joints {skeleton.joint_names[:8]}... onto the canonical "
        f"body: {why}; pin a joint map in conf/rig/<name>.yaml (`motionprior-data rig FILE` "
        "prints the detected one to start from)"
    )


def _point_after(t: _Tree, j: int) -> str | dict:
    """Where the segment starting at joint j ends: the far end of its chain (the end site of
    its last joint, else that joint), or an extension of the bone into j if nothing is there
    (the longest lever: a fingertip for a hand, so small carpal bones do not set it)."""
    chain = t.chain(j)
    last = chain[-1]
    end = t.s.end_sites.get(last)
    if end is not None and np.linalg.norm(end) > 1e-6:
        return f"{t.s.joint_names[last]}:end"
    if len(chain) > 1 and np.linalg.norm(sum(t.s.offsets[k] for k in chain[1:])) > 1e-6:
        return t.s.joint_names[last]
    return {"extend": 0.4}


def auto_rig(skeleton: Skeleton, positions: np.ndarray | None = None) -> Rig:
    """The joint map of a humanoid skeleton from its topology (see the module docstring).

    positions: (T, J, 3) or (J, 3) world joint positions of some frames of the motion, used
    to tell left from right where names do not, and to find the up axis (default: the rest
    pose, all rotations zero).
    """
    names = skeleton.joint_names
    if set(canonical.JOINTS) <= set(names):  # already the canonical body
        ends = {
            c: f"{c}:end" if skeleton.index(c) in skeleton.end_sites else {"extend": 0.4}
            for c in canonical.END_JOINTS
        }
        same = {c: c for c in canonical.JOINTS}
        return Rig("canonical", "auto", "y", tuple(canonical.JOINTS), same, ends)
    t = _Tree(skeleton)
    # pelvis: first joint from the root where the tree splits
    j = 0
    while len(t.major(j)) == 1:
        j = t.major(j)[0]
    pelvis, branches = j, t.major(j)
    if len(branches) < 2:
        raise _fail(skeleton, "no joint where the tree splits into legs and spine")
    upper = max(branches, key=lambda k: t.size[k])
    legs = [k for k in branches if k != upper]
    while len(legs) == 1:
        legs = t.major(legs[0])
    if len(legs) != 2:
        raise _fail(skeleton, f"{len(legs)} leg branches at {names[pelvis]}")
    # spine: from the upper branch to the first joint that splits into neck and two arms
    spine = [upper]
    while len(t.major(spine[-1])) < 3:
        nxt = t.major(spine[-1])
        if not nxt:
            raise _fail(skeleton, "no chest joint where the neck and both arms branch")
        spine.append(max(nxt, key=lambda k: t.size[k]))
    chest = spine[-1]
    top3 = sorted(t.major(chest), key=lambda k: -t.size[k])[:3]
    arms, neck_root = top3[:2], top3[2]
    joints: dict = {"pelvis": names[pelvis]}
    if len(spine) == 1:
        raise _fail(skeleton, "the chest branches right above the pelvis (no spine joint)")
    joints["spine"], joints["spine2"] = names[spine[0]], names[chest]
    joints["spine1"] = (
        {"between": ["spine", "spine2"]} if len(spine) == 2 else names[spine[len(spine) // 2]]
    )
    neck = t.chain(neck_root)
    heads = [k for k in neck[1:] if "head" in name_tokens(names[k])]
    if len(neck) < 2:
        raise _fail(skeleton, f"no head above {names[neck_root]}")
    head = heads[0] if heads else neck[min(2, len(neck) - 1)]
    joints["neck"], joints["head"] = names[neck_root], names[head]
    tops = [k for k in t.kids[head] if t.helper[k] and t.blen[k] > 1e-6 and not t.kids[k]]
    end = skeleton.end_sites.get(head)
    if end is not None and np.linalg.norm(end) > 1e-6:
        ends: dict = {"head": f"{names[head]}:end"}
    else:  # a head-top marker joint (Mixamo's HeadTop_End), else the neck's bone extended
        ends = {"head": names[tops[0]] if tops else {"extend": 0.9}}
    limbs = {}
    for arm in arms:
        c = t.chain(arm)
        if len(c) < 4:
            raise _fail(skeleton, f"arm chain from {names[arm]} has {len(c)} joints (< 4)")
        limbs[arm] = ("arm", c[:4])
    for leg in legs:
        c = t.chain(leg)
        if len(c) < 3:
            raise _fail(skeleton, f"leg chain from {names[leg]} has {len(c)} joints (< 3)")
        # the knee and the ankle close the two long bones (thigh, shin) of the chain
        pair = [t.blen[c[i]] + t.blen[c[i + 1]] for i in range(1, len(c) - 1)]
        k = 1 + int(np.argmax(pair))
        limbs[leg] = ("leg", [c[k - 1], c[k], c[k + 1]] + c[k + 2 : k + 3])
    sides = _sides(skeleton, positions, limbs, arms, legs, pelvis, chest)
    for root, (kind, c) in limbs.items():
        s = sides[root]
        if kind == "arm":
            for cj, n in zip(("collar", "shoulder", "elbow", "wrist"), c, strict=True):
                joints[f"{s}_{cj}"] = names[n]
            ends[f"{s}_wrist"] = _point_after(t, c[3])
        else:
            for cj, n in zip(("hip", "knee", "ankle"), c[:3], strict=True):
                joints[f"{s}_{cj}"] = names[n]
            if len(c) == 4:
                joints[f"{s}_toe"] = names[c[3]]
                ends[f"{s}_toe"] = _point_after(t, c[3])
            else:  # no toe joint: a static toe where the foot segment ends
                tip = _point_after(t, c[2])
                joints[f"{s}_toe"] = {"at": tip} if isinstance(tip, str) else {"at": names[c[2]]}
                ends[f"{s}_toe"] = {"extend": 0.35}
    up = _up_axis(skeleton, positions, pelvis, head)
    detect = tuple(sorted({v for v in joints.values() if isinstance(v, str)}))
    return Rig("auto", "auto", up, detect, joints, ends)


def _rest_positions(skeleton: Skeleton) -> np.ndarray:
    pos = np.zeros((skeleton.num_joints, 3))
    for j, p in enumerate(skeleton.parents):
        pos[j] = skeleton.offsets[j] + (pos[p] if p >= 0 else 0.0)
    return pos


def _frames(skeleton: Skeleton, positions: np.ndarray | None) -> np.ndarray:
    if positions is None:
        return _rest_positions(skeleton)[None]
    positions = np.asarray(positions, dtype=np.float64)
    return positions[None] if positions.ndim == 2 else positions


def _up_axis(skeleton: Skeleton, positions, pelvis: int, head: int) -> str:
    """ "y" or "z": the axis the head is above the pelvis along (most frames)."""
    pos = _frames(skeleton, positions)
    d = np.median(pos[:, head] - pos[:, pelvis], 0)
    axis = int(np.argmax(np.abs(d)))
    if axis == 0 or d[axis] < 0:
        raise _fail(skeleton, f"the head is not above the pelvis along +Y or +Z ({d.round(2)})")
    return "y" if axis == 1 else "z"


def _sides(skeleton, positions, limbs, arms, legs, pelvis, chest) -> dict[int, str]:
    """Left/right of each limb: by names when both limbs of a pair say so, else by pose (the
    limb on the side of up x forward is the left one; forward is where the toes point)."""
    names = skeleton.joint_names
    out = {}
    for pair in (arms, legs):
        said = [{name_side(names[j]) for j in limbs[r][1]} - {None} for r in pair]
        if all(len(s) == 1 for s in said) and said[0] != said[1]:
            for r, s in zip(pair, said, strict=True):
                out[r] = next(iter(s))
            continue
        feet = [limbs[r][1] for r in legs]
        if any(len(c) < 4 for c in feet):
            raise _fail(skeleton, "left and right cannot be told (no side in names, no toes)")
        pos = _frames(skeleton, positions)
        up = pos[:, chest] - pos[:, pelvis]
        fwd = sum(pos[:, c[3]] - pos[:, c[2]] for c in feet)
        a, b = (pos[:, limbs[r][1][1]] for r in pair)
        s = np.median(np.sum((a - b) * np.cross(up, fwd), axis=-1))
        out[pair[0]], out[pair[1]] = ("l", "r") if s > 0 else ("r", "l")
    return out
