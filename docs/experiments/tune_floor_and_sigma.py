"""Choose the covariance floor (reg_covar) and the marker noise (sigma_p, sigma_r).

Five held-out walking clips of four rigs (CMU ASF, CMU BVH, two Bandai, iClone), first 2.5 s at
120 Hz; an FA prior (K=50, d=5) fitted on the other walking clips (self db) with each floor;
full18 and sparse6 markers with three noise settings; plain IK as the baseline; the solver is
recon=gn (conf/recon/gn.yaml), as in the paper sweep. Prints one JSON line per setting (mean
rotation error over the moving joints, per clip, cm) and writes them all to the file given as
the first argument (default tune_floor_and_sigma.json).

    python docs/experiments/tune_floor_and_sigma.py runs/tune.json    # ~15 min on 2 cores
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import torch
import yaml

from motionprior.catalog import Catalog
from motionprior.dataset import load_canonical
from motionprior.evaluation.metrics import sequence_errors
from motionprior.evaluation.prior_cache import fit_or_load
from motionprior.markers import load_markerset, synthesize_markers
from motionprior.paths import config_dir, default_data_root
from motionprior.reconstruct import ReconConfig, Reconstructor, sequences_from_markers


def main(out: str = "tune_floor_and_sigma.json") -> None:
    torch.set_num_threads(1)
    cat = Catalog.read(default_data_root())
    walking = cat.select(category="walking")
    tests = [
        *walking.select(skeleton="cmu-asf").clips[:1],
        *walking.select(skeleton="cmu-bvh-31").clips[:1],
        *walking.select(skeleton="bandai-bvh").clips[:2],
        *walking.select(skeleton="iclone-cc-bvh").clips[:1],
    ]
    keys = {c.key for c in tests}
    train = [c for c in walking.clips if c.key not in keys]

    def load(clips):
        return load_canonical(cat, clips, 120, "runs/cache/motions", progress=False)

    refs = [m.slice(0, 300) for m in load(tests)]
    data_cfg = {"fps": 120, "window": 1, "stride": 4, "max_windows": 60000, "seed": 0}
    solver = yaml.safe_load((config_dir() / "recon" / "gn.yaml").read_text())
    rows = []
    for floor in [1e-6, 1e-4, 1e-3]:
        pc = {"name": "fa", "n_components": 50, "latent_dim": 5, "reg_covar": floor}
        pc.update(max_iter=100, tol=1e-4, seed=0)
        prior, feat, _ = fit_or_load(pc, train, load, data_cfg, "runs/cache/priors")
        for name in ["full18", "sparse6"]:
            ms = load_markerset(name)
            mk = [synthesize_markers(r, ms) for r in refs]
            seq = sequences_from_markers(
                [r.skeleton for r in refs], [p for p, _ in mk], [o for _, o in mk]
            )
            for sp, sr in [(0.01, 0.05), (0.005, 0.02), (0.002, 0.005)]:
                for use_prior in [True, False] if floor == 1e-6 else [True]:
                    cfg = ReconConfig(**{**solver, "sigma_p": sp, "sigma_r": sr})
                    rec = Reconstructor(
                        feat, prior if use_prior else None, ms, refs[0].skeleton, cfg
                    )
                    t0 = time.perf_counter()
                    out_ = rec.reconstruct(seq)
                    errs = [
                        sequence_errors(
                            r,
                            out_.local_rotations[b, : r.num_frames].numpy(),
                            out_.root_positions[b, : r.num_frames].numpy(),
                        )
                        for b, r in enumerate(refs)
                    ]
                    deg = [float(e.rot_deg[:, feat.moving].mean()) for e in errs]
                    row = {
                        "reg_covar": floor,
                        "markerset": name,
                        "sigma_p": sp,
                        "sigma_r": sr,
                        "prior": "fa" if use_prior else "none",
                        "err_deg": float(np.mean(deg)),
                        "per_clip_deg": [round(d, 2) for d in deg],
                        "err_cm": float(np.mean([e.pos_cm.mean() for e in errs])),
                        "seconds": round(time.perf_counter() - t0, 1),
                    }
                    rows.append(row)
                    print(json.dumps(row), flush=True)
    with open(out, "w") as f:
        json.dump({"clips": [c.key for c in tests], "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main(*sys.argv[1:])
