"""Reconstruction speed with sparse6, K=50, d=5 on a real clip: per-frame latency of one
sequence (median, p95) beside the paper's 23 ms / 42 fps, and frames/s with 64 sequences."""

from __future__ import annotations

import numpy as np
import torch

from bench.common import row
from motionprior.catalog import Catalog
from motionprior.dataset import load_canonical
from motionprior.evaluation.prior_cache import fit_or_load
from motionprior.markers import load_markerset, synthesize_markers
from motionprior.paths import default_data_root
from motionprior.reconstruct import ReconConfig, Reconstructor, sequences_from_markers

PAPER_MS = 23.0  # paper sec. 5.1: 42 fps, 0.023 s latency (i7 2.2 GHz)


def setup(solver_cfg: dict | None = None):
    cat = Catalog.read(default_data_root())
    walking = cat.select(category="walking")
    test = walking.select(skeleton="cmu-asf").clips[0]
    train = [c for c in walking.clips if c.key != test.key]

    def load(clips):
        return load_canonical(cat, clips, 120, "runs/cache/motions", progress=False)

    prior_cfg = {
        "name": "fa",
        "n_components": 50,
        "latent_dim": 5,
        "max_iter": 50,
        "tol": 1e-4,
        "seed": 0,
    }
    data_cfg = {"fps": 120, "window": 1, "stride": 4, "max_windows": 30000, "seed": 0}
    prior, feat, info = fit_or_load(prior_cfg, train, load, data_cfg, "runs/cache/priors")
    ref = load([test])[0]
    ms = load_markerset("sparse6")
    cfg = ReconConfig(**(solver_cfg or {}))
    rec = Reconstructor(feat, prior, ms, ref.skeleton, cfg)
    return rec, ref, ms, info


def main() -> None:
    torch.set_num_threads(1)  # small per-frame problems: one thread avoids scheduling stalls
    rec, ref, ms, info = setup()
    n, name = info.get("train_windows", "?"), ref.name.split("/")[-1]
    print(f"  prior: fa K=50 d=5 on {n} walking windows; test clip {name}")
    ref = ref.slice(0, 240)
    pos, rot = synthesize_markers(ref, ms)
    one = sequences_from_markers([ref.skeleton], [pos], [rot])
    out = rec.reconstruct(one)
    ms_frame = out.frame_seconds[1:] * 1000  # frame 0 starts cold (first_max_iter)
    med, p95 = np.median(ms_frame), np.percentile(ms_frame, 95)
    print(row("latency, 1 sequence, median (ms/frame)", med, PAPER_MS, "ms", "paper"))
    print(row("latency, 1 sequence, p95 (ms/frame)", p95, PAPER_MS, "ms", "paper"))
    print(row("throughput, 1 sequence (frames/s)", 1000 / med, 1000 / PAPER_MS, "fps", "paper"))
    B, T = 64, 120
    starts = np.linspace(0, ref.num_frames - T, B).astype(int)
    batch = sequences_from_markers(
        [ref.skeleton] * B, [pos[s : s + T] for s in starts], [rot[s : s + T] for s in starts]
    )
    out = rec.reconstruct(batch)
    fps = B * (T - 1) / out.frame_seconds[1:].sum()
    print(
        row(f"throughput, {B} sequences batched (frames/s)", fps, 1000 / PAPER_MS, "fps", "paper")
    )
    print(f"  mean L-BFGS iterations per frame: {out.iterations[:, 1:].float().mean():.1f}")
    print("  targets: latency <= 23 ms/frame; batched >= 1,000 frames/s (issue 4)")


if __name__ == "__main__":
    main()
