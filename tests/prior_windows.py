"""Real pose windows for the prior tests and benchmark (stand-in for the project's featurizer).

A window is [x_t, x_{t-1}]: the local joint rotations of two consecutive frames as rotation
vectors. Coordinates that never change over the loaded clips are dropped -- whole joints the
skeleton does not animate, and the rotation-vector components of 1- and 2-DOF ASF joints that
stay at 0 up to round-off (std < 1e-8 rad) -- so the windows have no constant columns (the
degenerate-data tests add those on purpose).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from motionprior.data.io import load_motion

ASF_DIR = "cyun9601__CMU-MOCAP-Data/data/CMU/asfamc/subjects"
#: CMU ASF/AMC clips on one skeleton (subjects 02 and 03): 1246 frames, D = 130.
ASF_CLIPS = (
    f"{ASF_DIR}/02/02_01.amc",
    f"{ASF_DIR}/02/02_02.amc",
    f"{ASF_DIR}/02/02_03.amc",
    f"{ASF_DIR}/03/03_01.amc",
)
#: CMU BVH clips (cgspeed conversion, 31 joints): 1228 frames, D = 178.
BVH_CLIPS = ("TMoCo__InverseKinematics/bvh/02_01.bvh", "TMoCo__InverseKinematics/bvh/05_06.bvh")


def catalog_clips(data_dir: Path, skeleton: str) -> list[str]:
    """Paths (relative to data_dir) of every catalog.csv clip on `skeleton`, e.g. 'cmu-asf'."""
    with open(data_dir / "catalog.csv", newline="") as f:
        return [r["path"] for r in csv.DictReader(f) if r["skeleton"] == skeleton]


def rotvec_frames(data_dir: Path, clip: str) -> np.ndarray:
    """(T, 3J) local joint rotations of one clip as rotation vectors (radians)."""
    m = load_motion(data_dir / clip)
    t, j = m.local_rotations.shape[:2]
    return Rotation.from_matrix(m.local_rotations.reshape(-1, 3, 3)).as_rotvec().reshape(t, 3 * j)


def real_windows(
    data_dir: Path, clips: Sequence[str] = ASF_CLIPS, *, stride: int = 1, min_std: float = 1e-8
) -> torch.Tensor:
    """(N, 2 D_pose) float64 windows [x_t, x_{t-1}] from `clips` (all on one skeleton).

    stride: keep every stride-th window of each clip. min_std: pose coordinates whose standard
    deviation over all clips is below it are dropped.
    """
    frames = [rotvec_frames(data_dir, c) for c in clips]
    keep = np.concatenate(frames).std(0) >= min_std
    windows = [np.concatenate([f[1:, keep], f[:-1, keep]], 1)[::stride] for f in frames]
    return torch.from_numpy(np.ascontiguousarray(np.concatenate(windows)))
