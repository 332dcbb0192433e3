"""Cross-rig consistency: the same CMU trial in two formats must give the same canonical
rotations. For every take of the catalog stored in more than one file (01_01 and 02_01: the
ASF/AMC original and a cgspeed / fairmotion BVH), prints the mean angle (degrees) between the
two files' canonical local rotations per joint, after aligning the files in time (the lag
that minimises the difference) and, separately, what is left once each joint's constant
offset (the mean rotation difference: a rest-pose convention) is removed. (The column for
`tolerance_deg` 0 went with that option: the retargeting is geometric now, issue 21.)

    python docs/experiments/unseen_crossrig.py
"""

from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from motionprior.data import canonical
from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.paths import default_data_root
from motionprior.ops.so3 import rotation_angle

CACHE = Path(os.environ.get("MOTIONPRIOR_CACHE", "runs/cache")) / "motions"


def angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, J) angle in degrees between rotation arrays (T, J, 3, 3)."""
    return np.degrees(rotation_angle(np.swapaxes(a, -1, -2) @ b))


def best_lag(a: np.ndarray, b: np.ndarray, max_lag: int = 60) -> int:
    """Frames to drop from the start of b (negative: of a) that best align the two."""
    best, lag = np.inf, 0
    for k in range(-max_lag, max_lag + 1):
        x, y = (a[-k:], b) if k < 0 else (a, b[k:])
        n = min(len(x), len(y))
        err = angle(x[:n], y[:n])[:, 1:].mean()
        if err < best:
            best, lag = err, k
    return lag


def main() -> None:
    cat = Catalog.read(default_data_root())
    takes = defaultdict(list)
    for c in cat.clips:
        takes[c.take_id].append(c)
    for take, clips in takes.items():
        if len(clips) < 2:
            continue
        motions = load_canonical(cat, clips, 120, CACHE, progress=False)
        a = motions[0].local_rotations
        for clip, m in zip(clips[1:], motions[1:], strict=True):
            b = m.local_rotations
            k = best_lag(a, b)
            x, y = (a[-k:], b) if k < 0 else (a, b[k:])
            n = min(len(x), len(y))
            x, y = x[:n], y[:n]
            raw = angle(x, y).mean(axis=0)
            # constant per-joint offset: mean of the relative rotations
            rel = Rotation.from_matrix((np.swapaxes(x, -1, -2) @ y).reshape(-1, 3, 3))
            rel = rel.as_matrix().reshape(n, -1, 3, 3)
            offs = np.stack(
                [Rotation.from_matrix(rel[:, j]).mean().as_matrix() for j in range(rel.shape[1])]
            )
            left = angle(x @ offs[None], y).mean(axis=0)
            print(f"take {take}: {clips[0].skeleton} vs {clip.skeleton}, lag {k}, {n} frames")
            print("| joint | mean diff deg | after a constant offset | offset deg |")
            print("|---|---:|---:|---:|")
            for j, name in enumerate(canonical.JOINTS):
                off = float(np.degrees(rotation_angle(offs[j])))
                print(f"| {name} | {raw[j]:.1f} | {left[j]:.1f} | {off:.1f} |")
            means = f"{raw[1:].mean():.1f} | {left[1:].mean():.1f} |"
            print(f"| mean (21 joints) | {means} |")


if __name__ == "__main__":
    main()
