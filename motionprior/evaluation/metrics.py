"""Reconstruction errors: degrees per joint angle per frame, cm per joint, root, jitter."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from motionprior.kinematics import ForwardKinematics
from motionprior.motion import Motion
from motionprior.rotations import rotation_angle


@dataclass
class SequenceErrors:
    """Per-frame errors of one reconstructed sequence against its reference.

    rot_deg:  (T, J) geodesic angle between reconstructed and reference local rotations.
    pos_cm:   (T, J) distance between reconstructed and reference joint positions.
    root_cm:  (T,) root position error.
    jitter:   (2,) mean joint acceleration (m/s^2) of the reconstruction and of the reference.
    """

    name: str
    rot_deg: np.ndarray
    pos_cm: np.ndarray
    root_cm: np.ndarray
    jitter: np.ndarray


def sequence_errors(
    reference: Motion, local_rotations: np.ndarray, root_positions: np.ndarray
) -> SequenceErrors:
    T = reference.num_frames
    rec = local_rotations[:T]
    rot = np.degrees(rotation_angle(np.swapaxes(reference.local_rotations, -1, -2) @ rec))
    fk = ForwardKinematics(reference.skeleton)
    p_ref, _ = fk(
        torch.as_tensor(reference.root_positions), torch.as_tensor(reference.local_rotations)
    )
    p_rec, _ = fk(torch.as_tensor(root_positions[:T]), torch.as_tensor(rec))
    p_ref, p_rec = p_ref.numpy(), p_rec.numpy()
    pos = 100.0 * np.linalg.norm(p_rec - p_ref, axis=-1)
    return SequenceErrors(
        reference.name,
        rot,
        pos,
        pos[:, 0],
        np.array([_jitter(p_rec, reference.fps), _jitter(p_ref, reference.fps)]),
    )


def _jitter(positions: np.ndarray, fps: float) -> float:
    if positions.shape[0] < 3:
        return 0.0
    acc = (positions[2:] - 2 * positions[1:-1] + positions[:-2]) * fps**2
    return float(np.linalg.norm(acc, axis=-1).mean())


def summarize(errors: list[SequenceErrors], joints: list[int], names: list[str]) -> dict:
    """Frame-weighted means over all sequences (each frame of each clip counts once).

    `joints`: the joints the rotation error averages over (the moving, non-root joints).
    """
    rot = np.concatenate([e.rot_deg for e in errors])  # (sum T, J)
    pos = np.concatenate([e.pos_cm for e in errors])
    frames = np.array([e.rot_deg.shape[0] for e in errors])
    jit = np.array([e.jitter for e in errors])
    per_clip = np.array([e.rot_deg[:, joints].mean() for e in errors])
    return {
        "err_deg": float(rot[:, joints].mean()),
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
