"""Reconstruction errors: degrees per joint angle per frame, cm per joint, root, jitter.

The paper's figure is the geodesic angle between reconstructed and reference local rotations,
in degrees, averaged over the 21 non-root canonical joints (the same set in every job) and the
frames. Beside it, the sparse-tracker literature's figures (AvatarPoser, AGRoL):
MPJPE (cm, world-frame joint positions, no alignment), MPJRE (degrees: mean absolute
difference of the axis-angle components of the 22 joints' rotations, the root's global
orientation and the 21 local ones) and jitter (mean jerk of the joint positions, m/s^3,
computed at 60 Hz; the literature prints it in 10^2 m/s^3).

Two figures that no body convention can move (they depend on positions and world
orientations only, not on how a rig or the canonical body splits a rotation between joints):
the world-frame bone-direction error (degrees between the reconstructed and reference
direction of every bone, parent joint -> joint, averaged over bones and frames) and the
observed segments' orientation error (geodesic angle between reconstructed and reference
world orientations of the segments a marker sits on: the root and the joints with a marker).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import roma
import torch

from motionprior.data.motion import Motion
from motionprior.data.skeleton import Skeleton
from motionprior.ops.kinematics import ForwardKinematics
from motionprior.ops.so3 import rotation_angle

JITTER_FPS = 60.0


@dataclass
class SequenceErrors:
    """Per-frame errors of one reconstructed sequence against its reference.

    rot_deg:  (T, J) geodesic angle between reconstructed and reference local rotations.
    pos_cm:   (T, J) distance between reconstructed and reference joint positions.
    root_cm:  (T,) root position error.
    jitter:   (2,) mean joint acceleration (m/s^2) of the reconstruction and of the reference.
    rotvec_abs_deg: (T, J) mean absolute axis-angle component difference per joint (MPJRE's
              term; the root's is its global orientation).
    jerk:     (2,) mean jerk (m/s^3) at 60 Hz of the reconstruction and of the reference.
    bone_deg: (T, J) angle between reconstructed and reference world direction of the bone
              from each joint's parent to it (NaN for the root and zero-length bones).
    seg_deg:  (T, J) geodesic angle between reconstructed and reference world orientations.
    """

    name: str
    rot_deg: np.ndarray
    pos_cm: np.ndarray
    root_cm: np.ndarray
    jitter: np.ndarray
    rotvec_abs_deg: np.ndarray | None = None
    jerk: np.ndarray | None = None
    bone_deg: np.ndarray | None = None
    seg_deg: np.ndarray | None = None


def sequence_errors(
    reference: Motion,
    local_rotations: np.ndarray,
    root_positions: np.ndarray,
    skeleton: Skeleton | None = None,
) -> SequenceErrors:
    """Errors of a reconstruction (local_rotations (T, J, 3, 3), root_positions (T, 3)).

    skeleton: the body the reconstruction was solved on (default the reference's own): its
    joint positions come from it, so a template-body reconstruction pays for wrong bones.
    """
    T = reference.num_frames
    rec = local_rotations[:T]
    rot = np.degrees(rotation_angle(np.swapaxes(reference.local_rotations, -1, -2) @ rec))
    p_ref, g_ref = ForwardKinematics(reference.skeleton)(
        torch.as_tensor(reference.root_positions), torch.as_tensor(reference.local_rotations)
    )
    p_rec, g_rec = ForwardKinematics(skeleton or reference.skeleton)(
        torch.as_tensor(root_positions[:T]), torch.as_tensor(rec)
    )
    p_ref, p_rec = p_ref.numpy(), p_rec.numpy()
    seg = np.degrees(rotation_angle(np.swapaxes(g_ref.numpy(), -1, -2) @ g_rec.numpy()))
    pos = 100.0 * np.linalg.norm(p_rec - p_ref, axis=-1)
    rotvec = np.degrees(
        np.abs(_rotvec(rec) - _rotvec(reference.local_rotations)).mean(axis=-1)
    )  # (T, J)
    return SequenceErrors(
        reference.name,
        rot,
        pos,
        pos[:, 0],
        np.array([_jitter(p_rec, reference.fps), _jitter(p_ref, reference.fps)]),
        rotvec,
        np.array([jerk(p_rec, reference.fps), jerk(p_ref, reference.fps)]),
        bone_direction_errors(p_rec, p_ref, reference.skeleton.parents),
        seg,
    )


def bone_direction_errors(p_rec: np.ndarray, p_ref: np.ndarray, parents: list[int]) -> np.ndarray:
    """(T, J) degrees between the world directions of the bones parent -> joint of two
    (T, J, 3) position sets; NaN for the root and for bones shorter than 1 mm."""
    par = np.array(parents)
    out = np.full(p_ref.shape[:2], np.nan)
    j = np.flatnonzero(par >= 0)
    a, b = p_rec[:, j] - p_rec[:, par[j]], p_ref[:, j] - p_ref[:, par[j]]
    na, nb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    cos = np.sum(a * b, -1) / np.maximum(na * nb, 1e-12)
    ang = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    out[:, j] = np.where((nb > 1e-3) & (na > 1e-3), ang, np.nan)
    return out


def _rotvec(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations -> (..., 3) rotation vectors (angle in [0, pi])."""
    return roma.rotmat_to_rotvec(torch.as_tensor(r)).numpy()


def _jitter(positions: np.ndarray, fps: float) -> float:
    if positions.shape[0] < 3:
        return 0.0
    acc = (positions[2:] - 2 * positions[1:-1] + positions[:-2]) * fps**2
    return float(np.linalg.norm(acc, axis=-1).mean())


def jerk(positions: np.ndarray, fps: float, at_fps: float = JITTER_FPS) -> float:
    """Mean jerk (m/s^3) of (T, J, 3) positions, resampled (linearly) to `at_fps` first, so
    clips of any rate compare with the 60 Hz figures of the literature. Motion slower than
    `at_fps` is not upsampled (interpolation kinks would be counted as jerk): native rate."""
    T = positions.shape[0]
    at_fps = min(at_fps, fps)
    t = np.arange(0.0, (T - 1) / fps + 1e-9, 1.0 / at_fps)
    if t.size < 4:
        return 0.0
    # linear interpolation onto the new grid, every joint and axis at once
    x = np.minimum(t * fps, T - 1)
    i0 = np.minimum(np.floor(x).astype(int), T - 2)
    w = (x - i0).reshape(-1, *([1] * (positions.ndim - 1)))
    p = positions[i0] * (1 - w) + positions[i0 + 1] * w
    d3 = (p[3:] - 3 * p[2:-1] + 3 * p[1:-2] - p[:-3]) * at_fps**3
    return float(np.linalg.norm(d3, axis=-1).mean())


def summarize(
    errors: list[SequenceErrors],
    joints: list[int],
    names: list[str],
    free_joints: list[int] | None = None,
) -> dict:
    """Frame-weighted means over all sequences (each frame of each clip counts once).

    `joints`: the joints the rotation error averages over (the 21 non-root canonical joints);
    `free_joints`: those of them no marker sits on (`err_deg_free`).
    """
    rot = np.concatenate([e.rot_deg for e in errors])  # (sum T, J)
    pos = np.concatenate([e.pos_cm for e in errors])
    frames = np.array([e.rot_deg.shape[0] for e in errors])
    jit = np.array([e.jitter for e in errors])
    per_clip = np.array([e.rot_deg[:, joints].mean() for e in errors])
    extra = {}
    if all(e.rotvec_abs_deg is not None for e in errors):
        extra["mpjre_deg"] = float(np.concatenate([e.rotvec_abs_deg for e in errors]).mean())
        jerks = np.array([e.jerk for e in errors])
        extra["jerk"] = float((jerks[:, 0] * frames).sum() / frames.sum())
        extra["jerk_ref"] = float((jerks[:, 1] * frames).sum() / frames.sum())
    if all(e.bone_deg is not None for e in errors):
        bone = np.concatenate([e.bone_deg for e in errors])
        extra["bone_dir_deg"] = float(np.nanmean(bone))
        extra["per_bone_deg"] = {
            names[j]: float(np.nanmean(bone[:, j]))
            for j in range(1, bone.shape[1])
            if np.isfinite(bone[:, j]).any()
        }
    if free_joints:
        extra["err_deg_free"] = float(rot[:, free_joints].mean())
        extra["joints_free"] = [names[j] for j in free_joints]
        if all(e.seg_deg is not None for e in errors):
            # observed segments: the root and the joints a marker sits on
            seen = [0] + [j for j in joints if j not in free_joints]
            seg = np.concatenate([e.seg_deg for e in errors])
            extra["seg_deg"] = float(seg[:, seen].mean())
            extra["joints_observed"] = [names[j] for j in seen]
    return {
        "err_deg": float(rot[:, joints].mean()),
        "joints": [names[j] for j in joints],
        "mpjpe_cm": float(pos.mean()),
        **extra,
        "err_cm": float(pos.mean()),
        "root_cm": float(pos[:, 0].mean()),
        "root_deg": float(rot[:, 0].mean()),
        "jitter": float((jit[:, 0] * frames).sum() / frames.sum()),
        "jitter_ref": float((jit[:, 1] * frames).sum() / frames.sum()),
        "err_deg_clip_mean": float(per_clip.mean()),
        "err_deg_clip_std": float(per_clip.std()),
        "frames": int(frames.sum()),
        "clips": len(errors),
        "per_joint_deg": {names[j]: float(rot[:, j].mean()) for j in range(rot.shape[1])},
        "per_joint_cm": {names[j]: float(pos[:, j].mean()) for j in range(pos.shape[1])},
        "per_clip_deg": {e.name: float(c) for e, c in zip(errors, per_clip, strict=True)},
    }
