"""Streaming latency of the recommended configuration against the paper's: the median of
`StreamingReconstructor.step` (one thread, sparse6, recon=gn) over the warm frames of a few
validation clips, each configuration's prior fitted on the same training clips (the whole
catalog minus the clips' source group, as in unseen_validate.py). The two are measured in
alternating rounds in one process, so the ratio is what counts (the machine is shared).

    python docs/experiments/unseen_latency.py [--rounds 3] [--frames 200]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch
import yaml

from motionprior.data import canonical
from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.paths import config_dir, default_data_root
from motionprior.evaluation.prior_cache import fit_or_load, window_options
from motionprior.evaluation.protocol import group_ids
from motionprior.features import PoseFeaturizer
from motionprior.recon.markers import load_markerset, synthesize_markers
from motionprior.recon.reconstructor import ReconConfig, Reconstructor
from motionprior.recon.stream import StreamingReconstructor

CACHE = os.environ.get("MOTIONPRIOR_CACHE", "runs/cache")  # paths.cache


def configuration(preset: str) -> tuple[dict, dict, dict]:
    """(prior, data, recon) options of conf/preset/<preset>.yaml over the defaults."""
    prior = yaml.safe_load((config_dir() / "prior" / "fa.yaml").read_text())
    data = yaml.safe_load((config_dir() / "data" / "walking.yaml").read_text())
    recon = yaml.safe_load((config_dir() / "recon" / "gn.yaml").read_text())
    over = yaml.safe_load((config_dir() / "preset" / f"{preset}.yaml").read_text()) or {}
    prior.update(over.get("prior", {}))
    data.update(over.get("data", {}))
    recon.update(over.get("recon", {}))
    return prior, data, recon


def main(rounds: int, frames: int) -> None:
    torch.set_num_threads(1)
    cat = Catalog.read(default_data_root())
    # two validation walks of unseen sources (unseen_validate.py's first Bandai and CMU ASF)
    keys = [
        "BandaiNamcoResearchInc__Bandai-Namco-Research-Motiondataset/"
        "Bandai-Namco-Research-Motiondataset-2/data/dataset-2_walk-turn-left_normal_002",
        "cyun9601__CMU-MOCAP-Data/data/CMU/asfamc/subjects/02/02_01",
    ]
    gid = group_ids(cat, "source")
    clips = [c for c in cat.clips if c.key in keys]

    def load(cl):
        return load_canonical(cat, cl, 120, f"{CACHE}/motions", progress=False)

    feat = PoseFeaturizer.full(len(canonical.JOINTS))
    ms = load_markerset("sparse6")
    streams = {}
    for preset in ("paper", "recommended"):
        prior_cfg, data, recon = configuration(preset)
        data["category"] = "walking"
        per_clip = []
        for clip in clips:
            train = [c for c in cat.clips if gid[c.key] != gid[clip.key]]
            data_cfg = {
                "fps": 120,
                "window": recon["window"],
                "stride": data["train_stride"],
                "max_windows": data["max_windows"],
                "seed": 0,
                **window_options(data),
            }
            prior, _, _ = fit_or_load(
                prior_cfg, train, load, data_cfg, f"{CACHE}/priors", featurizer=feat
            )
            ref = load([clip])[0].slice(0, frames)
            rec = Reconstructor(feat, prior, ms, ref.skeleton, ReconConfig(**recon))
            per_clip.append((rec, ref, synthesize_markers(ref, ms)))
        streams[preset] = per_clip
    lat: dict[str, list[float]] = {k: [] for k in streams}
    for _ in range(rounds):
        for preset, per_clip in streams.items():
            for rec, ref, (pos, rot) in per_clip:
                s = StreamingReconstructor(rec, ref.skeleton)
                for t in range(len(pos)):
                    t0 = time.perf_counter()
                    s.step(pos[t], rot[t])
                    if t:  # warm frames only
                        lat[preset].append((time.perf_counter() - t0) * 1e3)
    med = {k: float(np.median(v)) for k, v in lat.items()}
    for k, v in med.items():
        print(f"{k}: median {v:.2f} ms, p95 {np.percentile(lat[k], 95):.2f} ms ({len(lat[k])})")
    print(f"ratio recommended / paper: {med['recommended'] / med['paper']:.2f}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--frames", type=int, default=200)
    a = ap.parse_args()
    main(a.rounds, a.frames)
