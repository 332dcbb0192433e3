"""The template body: the canonical skeleton of an average adult, scaled to a subject's markers.

What the solver is given when the subject's own skeleton is unknown (`motionprior-reconstruct`
without `skeleton=`, `motionprior-eval eval.skeleton=template`): the paper's protocol instead
hands it the test clip's own bone lengths, an oracle a user never has.
"""

from __future__ import annotations

import numpy as np

from motionprior.data import canonical
from motionprior.data.skeleton import Skeleton
from motionprior.recon.markers import Markerset

# A template canonical body (CMU subject 02, ~1.7 m; metres): the subject of a recording given
# without `skeleton=` / `reference=` is this body, scaled to the recorded marker distances.
_TEMPLATE_OFFSETS = [
    [0.0, 0.0, 0.0],
    [0.0935, -0.1018, 0.0353],
    [0.0, -0.4286, 0.0],
    [0.0, -0.4113, 0.0],
    [0.0111, -0.0306, 0.1211],
    [-0.0909, -0.1018, 0.0353],
    [0.0, -0.4283, 0.0],
    [0.0, -0.4073, 0.0],
    [-0.013, -0.0357, 0.1204],
    [0.0, 0.0, 0.0],
    [0.0011, 0.116, -0.008],
    [0.0006, 0.1165, -0.0033],
    [0.0001, 0.1167, 0.0005],
    [0.0023, 0.1765, 0.0028],
    [0.0001, 0.1167, 0.0005],
    [0.1999, 0.051, -0.0098],
    [0.2746, 0.0, 0.0],
    [0.1894, 0.0, 0.0],
    [0.0001, 0.1167, 0.0005],
    [-0.1974, 0.0429, -0.0184],
    [-0.2837, 0.0, 0.0],
    [-0.1899, 0.0, 0.0],
]
_TEMPLATE_ENDS = {
    4: [0.0, 0.0, 0.0628],
    8: [0.0, 0.0, 0.063],
    13: [0.0007, 0.0918, -0.003],
    17: [0.1621, 0.0, 0.0],
    21: [-0.1694, 0.0, 0.0],
}


def template_skeleton(
    positions: np.ndarray | None = None, markerset: Markerset | None = None
) -> tuple[Skeleton, float]:
    """The template canonical body; with (T, M, 3) marker positions, uniformly scaled to them.

    The scale is the largest 99th-percentile distance between a marker and one on an ancestor
    joint (pelvis-head, pelvis-ankle, ...) over the template's bone-chain length between them:
    chains straighten at times (legs in a stride, the spine standing), so this is about the
    subject's size relative to the template (within ~10%: pass skeleton= for the real body).
    """
    skel = Skeleton(
        list(canonical.JOINTS),
        list(canonical.PARENTS),
        np.array(_TEMPLATE_OFFSETS),
        None,
        {k: np.array(v) for k, v in _TEMPLATE_ENDS.items()},
        "canonical",
    )
    if positions is None or markerset is None:
        return skel, 1.0
    scale = _marker_scale(skel, positions, markerset)
    return skel.scaled(scale), scale


def _marker_scale(skel: Skeleton, positions: np.ndarray, markerset: Markerset) -> float:
    joints = [skel.index(m.joint) for m in markerset.markers]
    offsets = [np.asarray(m.offset) for m in markerset.markers]

    def ancestors(j: int) -> list[int]:
        out = [j]
        while skel.parents[out[-1]] >= 0:
            out.append(skel.parents[out[-1]])
        return out

    ratios = []
    for a, ja in enumerate(joints):
        for b, jb in enumerate(joints):
            if ja == jb or ja not in ancestors(jb)[1:]:
                continue
            path = ancestors(jb)[: ancestors(jb).index(ja)]  # joints below ja down to jb
            length = sum(np.linalg.norm(skel.offsets[j]) for j in path)
            length += np.linalg.norm(offsets[a]) + np.linalg.norm(offsets[b])
            d = np.linalg.norm(positions[:, a] - positions[:, b], axis=-1)
            d = d[np.isfinite(d)]
            if length > 0.1 and d.size >= 10:
                ratios.append(np.percentile(d, 99) / length)
    return float(np.clip(max(ratios), 0.5, 2.0)) if ratios else 1.0
