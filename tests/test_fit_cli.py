"""`motionprior-fit`: fit a prior on a catalog selection, save it, log EM to TensorBoard."""

from __future__ import annotations

import json
import subprocess
import sys

import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from motionprior.features import PoseFeaturizer
from motionprior.priors import load_prior


def test_fit_saves_a_prior_and_logs_em(tmp_path, data_dir):
    out = tmp_path / "ppca-golf"
    cmd = [
        sys.executable, "-m", "motionprior.cli.fit", "prior=ppca", "data=golf", "data.db=self",
        "data.fps=30",
        "prior.n_components=3", "prior.latent_dim=2", "prior.max_iter=6",
        f"paths.runs={tmp_path}", f"out={out}",
    ]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    prior = load_prior(out / "prior.pt")
    meta = json.loads((out / "featurizer.json").read_text())
    feat = PoseFeaturizer.from_state_dict(meta["featurizer"])
    assert prior.name == "ppca" and prior.n_components == 3
    assert prior.n_features == (meta["window"] + 1) * feat.dim
    assert len(meta["clips"]) == 41  # every golf clip of the catalog
    assert torch.isfinite(prior.log_prob(prior.means)).all()
    ea = EventAccumulator(str(out / "tb"))
    ea.Reload()
    ll = [e.value for e in ea.Scalars("fit/mean_loglik")]
    assert len(ll) == len(meta["history"])
    assert all(b >= a - 1e-6 for a, b in zip(ll, ll[1:], strict=False))  # EM never decreases
