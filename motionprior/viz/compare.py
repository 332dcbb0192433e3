"""Joint positions of motions and per-joint position errors between two of them, by name."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import torch

from motionprior.data.motion import Motion
from motionprior.ops.kinematics import ForwardKinematics


def joint_positions(motion: Motion) -> np.ndarray:
    """(T, J, 3) world joint positions of `motion`, metres (forward kinematics)."""
    fk = ForwardKinematics(motion.skeleton)
    lt = None if motion.local_translations is None else torch.as_tensor(motion.local_translations)
    with torch.no_grad():
        pos, _ = fk(
            torch.as_tensor(motion.root_positions), torch.as_tensor(motion.local_rotations), lt
        )
    return pos.numpy()


@dataclass
class Comparison:
    """Per-frame, per-joint position errors of `other` against `reference`.

    errors:  (T, J_other) distance of each of other's joints to the reference joint of the same
             name, in `unit`; NaN for joints the reference lacks. T is the overlap of the two.
    frames:  T, the number of frames compared (from each motion's start).
    matched: names of the joints compared.
    notes:   human-readable remarks (resampling, overlap, unmatched joints).
    """

    errors: np.ndarray
    frames: int
    matched: list[str]
    unit: str = "cm"
    notes: list[str] = field(default_factory=list)

    def mean_per_joint(self) -> np.ndarray:
        """(J_other,) mean error over frames (NaN for unmatched joints)."""
        if not self.frames:
            return np.full(self.errors.shape[1], np.nan)
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns: unmatched joints
            return np.nanmean(self.errors, axis=0)

    def mean(self) -> float:
        """Mean over frames and matched joints."""
        return float(np.nanmean(self.errors)) if np.isfinite(self.errors).any() else float("nan")


_UNIT_SCALE = {"m": 1.0, "cm": 100.0, "mm": 1000.0}


def compare_positions(reference: Motion, other: Motion, unit: str = "cm") -> Comparison:
    """Position errors of `other` against `reference`, joint by joint name, frame by frame.

    Both are taken at the reference's frame rate (`other` is resampled if its rate differs),
    and compared over their overlap (the shorter one's frames from the start).
    Raises ValueError when no joint name is shared.
    """
    if unit not in _UNIT_SCALE:
        raise ValueError(f"unit must be one of {sorted(_UNIT_SCALE)}, got {unit!r}")
    notes = []
    if abs(other.fps - reference.fps) > 1e-6 * reference.fps:
        notes.append(
            f"{other.name or 'second motion'} resampled from {other.fps:g} to "
            f"{reference.fps:g} fps to compare"
        )
        other = other.resample(reference.fps)
    ref_names, oth_names = reference.skeleton.joint_names, other.skeleton.joint_names
    ref_index = {n: i for i, n in enumerate(ref_names)}
    pairs = [(i, ref_index[n]) for i, n in enumerate(oth_names) if n in ref_index]
    if not pairs:
        raise ValueError(
            "the two motions share no joint names; retarget both to the canonical body "
            "(e.g. Catalog.load) to compare them"
        )
    unmatched = [n for n in oth_names if n not in ref_index]
    if len(pairs) < len(oth_names) / 2:
        notes.append(
            f"only {len(pairs)} of {len(oth_names)} joints share a name: the two are on "
            "different skeletons (retarget both to the canonical body to compare every joint)"
        )
    if unmatched:
        notes.append(f"{len(unmatched)} joint(s) without a match left uncoloured: {unmatched}")
    t = min(reference.num_frames, other.num_frames)
    if reference.num_frames != other.num_frames:
        notes.append(
            f"frame counts differ ({reference.num_frames} vs {other.num_frames}): comparing the "
            f"first {t} frames ({t / reference.fps:.2f} s)"
        )
    p_ref = joint_positions(reference.slice(0, t))
    p_oth = joint_positions(other.slice(0, t))
    errors = np.full((t, len(oth_names)), np.nan)
    oi, ri = np.array(pairs).T
    errors[:, oi] = np.linalg.norm(p_oth[:, oi] - p_ref[:, ri], axis=-1) * _UNIT_SCALE[unit]
    return Comparison(errors, t, [oth_names[i] for i in oi], unit, notes)
