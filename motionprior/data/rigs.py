"""Rig descriptions (conf/rig/*.yaml): units, joint map onto the canonical body, rest pose."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from motionprior.data import canonical
from motionprior.data.paths import config_dir
from motionprior.data.skeleton import Skeleton


@dataclass(frozen=True)
class Rig:
    """How one family of skeletons maps onto the canonical body.

    joints: canonical joint -> native joint name (the canonical joint takes that joint's global
            orientation), or {"between": [a, b]} (a joint the rig lacks between canonical joints
            a and b: placed at b, it takes half of the bend from a to b), or {"at": "N:end"}
            (placed at a native point, never rotates).
    ends:   canonical end joint -> native point ("Joint" or "Joint:end") or {"extend": f}.
    rest:   "bind" (rotations all zero) or "pose" (`rest_pose`: native joint -> rotation vector
            in radians, e.g. a T-pose or standing frame taken from the rig's own data).
    tolerance_deg: bones of the rest pose within this angle of their canonical T-pose
            direction are left as they are; others are swung onto it.
    twist:  canonical limb joint (shoulders, hips) -> degrees to twist that limb about its own
            axis in the T-pose, so that the elbow / knee hinge flexes about the canonical axis
            (see `calibrate_twist`; the values in conf/rig come from the rig's data).
    """

    name: str
    units: str
    up: str
    rest: str
    detect: tuple[str, ...]
    joints: dict
    ends: dict
    rest_pose: dict = field(default_factory=dict)
    tolerance_deg: float = 15.0
    twist: dict = field(default_factory=dict)

    def native(self, joint: str) -> str | None:
        """The native joint a canonical joint follows, or None if it is static."""
        spec = self.joints[joint]
        return spec if isinstance(spec, str) else None


def rig_dir() -> Path:
    return config_dir() / "rig"


@cache
def load_rig(name: str) -> Rig:
    path = rig_dir() / f"{name}.yaml"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in rig_dir().glob("*.yaml")))
        raise KeyError(f"unknown rig {name!r}; known rigs: {known}")
    cfg = yaml.safe_load(path.read_text())
    missing = [j for j in canonical.JOINTS if j not in cfg["joints"]]
    if missing:
        raise ValueError(f"{path}: joint map lacks canonical joints {missing}")
    rest = cfg.get("rest", "bind")
    return Rig(
        name=cfg["name"],
        units=str(cfg.get("units", "auto")),
        up=cfg.get("up", "y"),
        rest=rest,
        detect=tuple(cfg.get("detect", ())),
        joints=dict(cfg["joints"]),
        ends=dict(cfg.get("ends", {})),
        rest_pose=dict(cfg.get("rest_pose") or {}),
        tolerance_deg=float(cfg.get("tolerance_deg", 15.0 if rest == "bind" else 0.0)),
        twist={k: float(v) for k, v in (cfg.get("twist") or {}).items()},
    )


def all_rigs() -> list[Rig]:
    return [load_rig(p.stem) for p in sorted(rig_dir().glob("*.yaml"))]


def detect_rig(skeleton: Skeleton) -> Rig:
    """The rig whose `detect` joints all exist in `skeleton` and whose joint map resolves.

    When several match, the one with most `detect` names wins (60-ref over 59, e.g.).
    """
    names = set(skeleton.joint_names)
    best: Rig | None = None
    for rig in all_rigs():
        if not set(rig.detect) <= names:
            continue
        if any(rig.native(j) is not None and rig.native(j) not in names for j in canonical.JOINTS):
            continue
        if best is None or len(rig.detect) > len(best.detect):
            best = rig
    if best is None:
        raise KeyError(
            f"no rig in {rig_dir()} matches skeleton with joints {skeleton.joint_names[:8]}...; "
            "add a conf/rig/<name>.yaml with a joint map"
        )
    return best


def rest_rotations(rig: Rig, skeleton: Skeleton) -> np.ndarray:
    """(J, 3, 3) native local rotations of the rig's rest pose."""
    rots = np.broadcast_to(np.eye(3), (skeleton.num_joints, 3, 3)).copy()
    if rig.rest == "pose":
        # Joints a file variant lacks (iClone's optional RL_BoneRoot) are skipped: the pelvis is
        # re-aligned to the canonical facing anyway.
        for name, rotvec in rig.rest_pose.items():
            if name in skeleton.joint_names:
                rots[skeleton.index(name)] = Rotation.from_rotvec(rotvec).as_matrix()
    elif rig.rest != "bind":
        raise ValueError(f"rig {rig.name}: rest must be 'bind' or 'pose', got {rig.rest!r}")
    return rots


def rest_pose_from_frame(
    local_rotations: np.ndarray, skeleton: Skeleton, tol: float = 1e-6
) -> dict:
    """{joint: rotation vector} of one frame's (J, 3, 3) local rotations, for `rest_pose`."""
    rotvecs = Rotation.from_matrix(local_rotations).as_rotvec()
    return {
        name: [round(float(x), 6) for x in rv]
        for name, rv in zip(skeleton.joint_names, rotvecs, strict=True)
        if np.linalg.norm(rv) > tol
    }
