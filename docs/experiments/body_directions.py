"""How much of the no-skeleton error is bone lengths, how much bone directions?

    python docs/experiments/body_directions.py      # after the oracle job below, ~3 min

Needs `runs/oracle_walk` (motionprior-eval experiment=paper hydra.mode=RUN data=walking
data.db=self prior=fa markerset=sparse6 hydra.run.dir=runs/oracle_walk): its fold 1's test
clips (first 2 s) and its cached prior (runs/cache/priors; the key is printed by the job). Each
clip is solved from exact sparse6 trackers on its joints on three bodies: the subject's own
skeleton (the oracle), the template's bone directions with the subject's bone lengths (a
perfect length calibration), and the template scaled to the markers.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.evaluation.metrics import sequence_errors
from motionprior.features import PoseFeaturizer
from motionprior.priors import load_prior
from motionprior.recon.calibration import skeleton_with_bones
from motionprior.recon.markers import load_markerset, synthesize_markers
from motionprior.recon.reconstructor import ReconConfig, Reconstructor, sequences_from_markers
from motionprior.recon.template import template_skeleton


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default="/work/shared/data")
    ap.add_argument("--prior", default="runs/cache/priors/2eab7d908097227cd7ea.prior")
    ap.add_argument("--frames", type=int, default=240)
    a = ap.parse_args()
    torch.set_num_threads(1)
    cat = Catalog.read(a.data, str(Path(a.data) / "catalog.csv"))
    fold = json.loads(Path("runs/oracle_walk/splits.json").read_text())["folds"][0]
    by = {c.key: c for c in cat.clips}
    prior, feat, ms = load_prior(a.prior), PoseFeaturizer.full(22), load_markerset("sparse6")
    clips = [by[k] for k in fold["test"]]
    for ref in load_canonical(cat, clips, 120, "runs/cache/motions", False):
        ref = ref.slice(0, a.frames)
        pos, rot = synthesize_markers(ref, ms)
        tpl, _ = template_skeleton(pos, ms)
        lengths = np.linalg.norm(ref.skeleton.offsets[1:], axis=1, keepdims=True)
        dirs = tpl.offsets[1:] / np.maximum(np.linalg.norm(tpl.offsets[1:], axis=1)[:, None], 1e-9)
        out = []
        for body in (ref.skeleton, skeleton_with_bones(tpl, dirs * lengths), tpl):
            rec = Reconstructor(feat, prior, ms, body, ReconConfig())
            r = rec.reconstruct(sequences_from_markers([body], [pos], [rot]))
            e = sequence_errors(
                ref, r.local_rotations[0].numpy(), r.root_positions[0].numpy(), body
            )
            out.append(float(e.rot_deg[:, 1:].mean()))
        print(f"{ref.name}: subject {out[0]:.2f}, template directions + subject lengths "
              f"{out[1]:.2f}, template {out[2]:.2f} deg", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
