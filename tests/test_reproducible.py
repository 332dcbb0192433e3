"""The same input and config give the same output, bit for bit: a subject calibration run twice
on the same markers (synthetic skin markers of a real clip, CMU subject 03, with noise and
gaps; a small fa prior on two other walks) gives the same body, offsets and poses."""

from __future__ import annotations

import warnings

import numpy as np
import torch
import yaml

from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.paths import config_dir
from motionprior.evaluation.prior_cache import training_windows
from motionprior.features import PoseFeaturizer
from motionprior.priors import build_prior
from motionprior.recon.calibration import calibrate
from motionprior.recon.markers import synthesize_markers
from motionprior.recon.physical_markers import load_physical_markerset
from motionprior.recon.reconstructor import ReconConfig
from motionprior.recon.template import template_skeleton


def test_calibration_twice_is_bit_for_bit_the_same(data_dir, tmp_path):
    cat = Catalog.read(data_dir)
    walks = cat.select(category="walking")
    clips = [c for c in walks.clips if c.path.endswith(("02_01.amc", "02_02.amc", "03_01.amc"))]
    motions = load_canonical(cat, clips, 60, tmp_path, progress=False)
    test = next(m for m, c in zip(motions, clips, strict=True) if "03_01" in c.path)
    train = [m for m in motions if m is not test]
    feat = PoseFeaturizer.fit(train)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        X = training_windows(train, feat, window=1, stride=4)
        prior = build_prior("fa", n_components=4, latent_dim=2, max_iter=20, seed=0).fit(X)
    ps = load_physical_markerset("cmu41")
    rng = np.random.default_rng(0)
    pos, _ = synthesize_markers(test.slice(0, 60), ps.as_markerset(ps.offsets))
    pos += rng.normal(0, 0.0015, pos.shape)
    pos[rng.random(pos.shape[:2]) < 0.1] = np.nan
    cfg = ReconConfig(**yaml.safe_load((config_dir() / "recon" / "gn.yaml").read_text()))
    skel0, _ = template_skeleton(pos, ps.as_markerset())
    runs = [calibrate(pos.copy(), ps, feat, prior, skel0, cfg, joint_iter=5) for _ in range(2)]
    a, b = runs
    assert a.rms_mm == b.rms_mm
    assert np.array_equal(a.skeleton.offsets, b.skeleton.offsets)
    assert np.array_equal(a.offsets, b.offsets)
    assert np.array_equal(a.poses, b.poses)
    assert a.scales == b.scales
    # and the calibration did something (a body moved off the template), so equality means
    # the same path through the same steps, not two no-ops
    assert a.rms_mm[-1] < a.rms_mm[0] and not np.array_equal(a.skeleton.offsets, skel0.offsets)
    assert torch.equal(torch.as_tensor(a.offsets), torch.as_tensor(b.offsets))
