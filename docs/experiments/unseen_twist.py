"""Where each rig keeps limb twist: per rig (up to 4 clips), the mean +- sd (degrees) of the
twist of canonical shoulders, elbows, wrists, hips, knees, ankles, neck, head and spine about
their own T-pose bone axis. A rig that counts forearm twist at the elbow and another at the
wrist give a prior two different places for one posture.

    python docs/experiments/unseen_twist.py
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

CACHE = Path(os.environ.get("MOTIONPRIOR_CACHE", "runs/cache")) / "motions"  # paths.cache
JOINTS = ("l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist")
JOINTS += ("l_hip", "l_knee", "l_ankle", "neck", "head", "spine")


def main(clips_per_rig: int = 4) -> None:
    cat = Catalog.read(default_data_root())
    by_rig = defaultdict(list)
    for c in cat.clips:
        by_rig[c.skeleton].append(c)
    print("| rig | " + " | ".join(JOINTS) + " |")
    print("|---|" + "---:|" * len(JOINTS))
    for rig, clips in by_rig.items():
        motions = load_canonical(cat, clips[:clips_per_rig], 120, CACHE, False)
        cells = []
        for j in JOINTS:
            i, axis = canonical.INDEX[j], canonical.T_DIRECTIONS[canonical.INDEX[j]]
            q = np.concatenate(
                [Rotation.from_matrix(m.local_rotations[:, i]).as_quat() for m in motions]
            )
            t = 2 * np.arctan2(q[:, :3] @ axis, q[:, 3])
            t = np.degrees((t + np.pi) % (2 * np.pi) - np.pi)
            cells.append(f"{t.mean():+.0f} ± {t.std():.0f}")
        print(f"| {rig} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
