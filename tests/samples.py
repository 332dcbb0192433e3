"""Small real samples of the catalog for the fast suite: one clip per rig (+ the CMU pairs)."""

from __future__ import annotations

from pathlib import Path

from motionprior.data.catalog import Catalog, Clip

PAIR_01_01 = (
    "cyun9601__CMU-MOCAP-Data/data/CMU/asfamc/subjects/01/01_01.amc",
    "facebookresearch__fairmotion/tests/data/01_01.bvh",
)
PAIR_02_01 = (
    "cyun9601__CMU-MOCAP-Data/data/CMU/asfamc/subjects/02/02_01.amc",
    "TMoCo__InverseKinematics/bvh/02_01.bvh",
)
SMALL_BVH = "TMoCo__InverseKinematics/bvh/02_01.bvh"  # 343 frames, CMU 31-joint
SMALL_AMC = "cyun9601__CMU-MOCAP-Data/data/CMU/asfamc/subjects/02/02_01.amc"


def one_per_rig(root: Path) -> list[Clip]:
    """The shortest clip of every skeleton label in the catalog."""
    best: dict[str, Clip] = {}
    for c in Catalog.read(root):
        if c.skeleton not in best or c.frames < best[c.skeleton].frames:
            best[c.skeleton] = c
    return [best[k] for k in sorted(best)]


def quick_prior(data_dir: Path, runs: Path, latent_dim: int = 4, max_iter: int = 30) -> list[str]:
    """motionprior-reconstruct overrides for a quick prior: FA, K=4, on eight Bandai walks at
    30 Hz, cached under `runs`, no progress bars."""
    return [
        f"data.root={data_dir}",
        "data.db=self",  # walks only (the recommended preset trains on the whole catalog)
        "data.fps=30",
        "train.skeleton=bandai-bvh",
        "train.limit=8",
        "prior.n_components=4",
        f"prior.latent_dim={latent_dim}",
        f"prior.max_iter={max_iter}",
        f"paths.runs={runs}",
        "progress=false",
    ]
