"""A second, independent generator of CMU 41-marker takes (issue 20, item 2): the labels of
conf/markerset/cmu41.yaml, attached other than its guesses, written as a C3D with ezc3d.

    python docs/experiments/second_generator.py OUT.c3d [--clip KEY] [--seconds 4] [--seed 0]
    motionprior-reconstruct markers=OUT.c3d markerset=cmu41 reference=<the clip's file> ...

Labelled synthetic (the ground truth is needed). On the clip's canonical reference body, each
marker sits where cmu41.yaml puts it in the rest pose, but moves with another segment where a
lab's placement plausibly differs (C7 and CLAV with the neck, T10 with spine1, the shoulder
markers with the upper arm, the toe markers with the toe), and every marker is moved by a
random N(0, 1.5 cm) per axis on its segment; 1.5 mm noise, ~9% of samples missing in bursts of
12 frames; Z up, millimetres. Only the set's labels and rest-pose guesses are read from the
code under test's configuration; the kinematics, gaps and file writing are this file's own.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import ezc3d
import numpy as np
import yaml

from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog

#: label -> the segment (canonical joint) it moves with here, where that differs from the set's
ATTACH = {
    "C7": "neck",
    "CLAV": "neck",
    "T10": "spine1",
    "LSHO": "l_shoulder",
    "RSHO": "r_shoulder",
    "LTOE": "l_toe",
    "RTOE": "r_toe",
}


def world_pose(skeleton, root, local):
    """Own forward kinematics: global positions (T, J, 3), rotations (T, J, 3, 3)."""
    T, J = local.shape[:2]
    pos, rot = np.zeros((T, J, 3)), np.zeros((T, J, 3, 3))
    for j, p in enumerate(skeleton.parents):
        if p < 0:
            pos[:, j], rot[:, j] = root, local[:, j]
        else:
            rot[:, j] = rot[:, p] @ local[:, j]
            pos[:, j] = pos[:, p] + np.einsum("tab,b->ta", rot[:, p], skeleton.offsets[j])
    return pos, rot


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--data", default="/work/shared/data")
    ap.add_argument("--clip", default="cyun9601__CMU-MOCAP-Data/data/CMU/asfamc/subjects/03/03_03")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    cat = Catalog.read(a.data, str(Path(a.data) / "catalog.csv"))
    clip = next(c for c in cat.clips if c.key == a.clip)
    ref = load_canonical(cat, [clip], 120, None, False)[0]
    ref = ref.slice(0, int(a.seconds * ref.fps))
    sk = ref.skeleton
    cfg = yaml.safe_load((Path(__file__).parents[2] / "conf/markerset/cmu41.yaml").read_text())
    rest_p, _ = world_pose(sk, np.zeros((1, 3)), np.repeat(np.eye(3)[None, None], sk.num_joints, 1))
    names = list(cfg["markers"])
    pos, rot = world_pose(sk, ref.root_positions, ref.local_rotations)
    out = np.empty((ref.num_frames, len(names), 3))
    for m, label in enumerate(names):
        spec = cfg["markers"][label]
        j0 = sk.index(spec["joint"])
        x = rest_p[0, j0] + np.asarray(spec["offset"], dtype=float)  # rest frames = world axes
        j1 = sk.index(ATTACH.get(label, spec["joint"]))
        off = x - rest_p[0, j1] + rng.normal(scale=0.015, size=3)
        out[:, m] = pos[:, j1] + np.einsum("tab,b->ta", rot[:, j1], off)
    out += rng.normal(scale=0.0015, size=out.shape)
    T, M = out.shape[:2]
    gap = np.zeros((T, M), dtype=bool)
    for m in range(M):
        for s in np.flatnonzero(rng.random(T) < 0.09 / 12 / 0.91):
            gap[s : s + 12, m] = True
    out[gap] = np.nan
    lab = np.stack([out[..., 0], -out[..., 2], out[..., 1]], -1) * 1000.0  # Y up m -> Z up mm
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(ref.fps)]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(names)
    pts = np.ones((4, M, T))
    pts[:3] = lab.transpose(2, 1, 0)
    c["data"]["points"] = pts
    c.add_parameter("POINT", "UNITS", "mm")
    c.add_parameter("POINT", "X_SCREEN", "+X")
    c.add_parameter("POINT", "Y_SCREEN", "+Z")
    c.write(a.out)
    print(f"wrote {a.out}: {T} frames, {M} markers, {100 * gap.mean():.1f}% missing; reference "
          f"{Path(a.data) / clip.path}")  # fmt: skip


if __name__ == "__main__":
    main()
