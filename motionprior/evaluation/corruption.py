"""Marker input as a sensor gives it: Gaussian noise and missing samples (random and bursts)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def corrupt_markers(
    positions: np.ndarray,
    rotations: np.ndarray | None,
    *,
    noise_cm: float = 0.0,
    noise_deg: float = 0.0,
    dropout: float = 0.0,
    burst_frames: int = 1,
    rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Noisy copies of (T, M, 3) positions and (T, M, 3, 3) orientations, NaN where missing.

    noise_cm / noise_deg: standard deviation of isotropic position noise, and of the angle of a
    random-axis orientation error. dropout: fraction of samples removed, in bursts of
    `burst_frames` consecutive frames per marker (1 = independent samples).
    """
    rng = rng or np.random.default_rng(0)
    T, M = positions.shape[:2]
    pos = (
        positions + rng.normal(scale=noise_cm / 100.0, size=positions.shape)
        if noise_cm
        else positions.copy()
    )
    rot = None if rotations is None else rotations.copy()
    if rot is not None and noise_deg:
        err = Rotation.from_rotvec(
            rng.normal(scale=np.deg2rad(noise_deg) / np.sqrt(3), size=(T * M, 3))
        )
        rot = (Rotation.from_matrix(rot.reshape(-1, 3, 3)) * err).as_matrix().reshape(T, M, 3, 3)
    if dropout > 0:
        missing = burst_mask(T, M, dropout, burst_frames, rng)
        pos[missing] = np.nan
        if rot is not None:
            rot[missing] = np.nan
    return pos, rot


def burst_mask(T: int, M: int, fraction: float, burst: int, rng: np.random.Generator) -> np.ndarray:
    """(T, M) bool: about `fraction` of samples True, in runs of `burst` frames per marker."""
    if not 0 <= fraction < 1:
        raise ValueError(f"dropout must be in [0, 1), got {fraction}")
    burst = max(1, int(burst))
    mask = np.zeros((T, M), dtype=bool)
    # burst starts: Bernoulli per frame so that the expected covered fraction is `fraction`
    p = fraction / (burst * (1 - fraction) + fraction)
    starts = rng.random((T, M)) < p
    for k in range(burst):  # widen each start into a burst (a loop over burst length only)
        mask[k:] |= starts[: T - k]
    return mask


def random_mounts(
    M: int, offset_cm: float, rotation_deg: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Trackers strapped off their joints: (M, 3) offsets of `offset_cm` in random directions
    (metres, joint frames) and (M, 3, 3) rotations of `rotation_deg` about random axes."""
    d = rng.normal(size=(M, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    axis = rng.normal(size=(M, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    rot = Rotation.from_rotvec(axis * np.deg2rad(rotation_deg)).as_matrix()
    return d * offset_cm / 100.0, rot


def strap_trackers(
    positions: np.ndarray, rotations: np.ndarray, offsets: np.ndarray, mounts: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """What trackers strapped at (M, 3) offsets with (M, 3, 3) mounting rotations read, from
    their joints' (T, M, 3) positions and (T, M, 3, 3) rotations: p_j + R_j o, R_j R_m."""
    pos = positions + (rotations @ offsets[None, :, :, None])[..., 0]
    return pos, rotations @ mounts[None]
