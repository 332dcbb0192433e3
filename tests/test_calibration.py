"""Subject calibration on synthetic skin markers of a real clip (CMU subject 03; the template
body is subject 02's): the body Jacobian is exact, and calibrating from the template brings
the limb bones to the reference's lengths and the marker residual to the noise."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch
import yaml

from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.paths import config_dir
from motionprior.evaluation.prior_cache import training_windows
from motionprior.features import PoseFeaturizer
from motionprior.ops.kinematics import ForwardKinematics
from motionprior.priors import build_prior
from motionprior.recon.calibration import (
    GROUPS,
    _body_jacobian,
    body_basis,
    bone_length_errors,
    calibrate,
    skeleton_with_bones,
)
from motionprior.recon.markers import synthesize_markers
from motionprior.recon.physical_markers import load_physical_markerset
from motionprior.recon.reconstructor import ReconConfig
from motionprior.recon.template import template_skeleton

LIMBS = ("l_knee", "r_knee", "l_ankle", "r_ankle", "l_elbow", "r_elbow", "l_wrist", "r_wrist")
#: thigh, shank, upper arm: pinned by markers on both ends (the forearm is not asserted: the
#: hand markers sit at the wrist, and in a walk the wrist bends so little that the forearm's
#: length trades against their offsets -- it lands 1-25% off depending on the prior)
PINNED = ("l_knee", "r_knee", "l_ankle", "r_ankle", "l_elbow", "r_elbow")


@pytest.fixture(scope="module")
def setup(data_dir, tmp_path_factory):
    """A tiny fa prior (K=4, d=2) on subject 02's two ASF walks and two Bandai walks at 60 Hz
    (the featurizer then has the CMU rig's moving joints); subject 03's 03_01 held out."""
    cat = Catalog.read(data_dir)
    walks = cat.select(category="walking")
    cmu = [c for c in walks.clips if c.path.endswith(("02_01.amc", "02_02.amc", "03_01.amc"))]
    bandai = cat.select(category="walking", skeleton="bandai-bvh").clips[:2]
    cache = tmp_path_factory.mktemp("motions")
    motions = load_canonical(cat, cmu + bandai, 60, cache, progress=False)
    test = next(m for m, c in zip(motions, cmu + bandai, strict=True) if "03_01" in c.path)
    train = [m for m in motions if m is not test]
    feat = PoseFeaturizer.fit(train)
    X = training_windows(train, feat, window=1, stride=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prior = build_prior("fa", n_components=8, latent_dim=4, max_iter=30, seed=0).fit(X)
    return feat, prior, test.slice(0, 120)


def test_body_jacobian_is_exact(setup):
    """Marker positions are linear in (bones, offsets) at fixed rotations: J dz is exact."""
    _, _, test = setup
    ps = load_physical_markerset("cmu41")
    joints = np.array([test.skeleton.index(m.joint) for m in ps.markers])
    fk = ForwardKinematics(test.skeleton)
    rot = torch.as_tensor(test.local_rotations[:5])
    root = torch.as_tensor(test.root_positions[:5])
    _, glob = fk(root, rot)
    for basis, _ in (body_basis(test.skeleton, None), body_basis(test.skeleton, GROUPS, LIMBS)):
        jac = _body_jacobian(glob, test.skeleton, joints, basis)  # (5, M, 3, n_z + 3M)
        nz = basis.shape[1]
        rng = np.random.default_rng(0)
        dz = torch.as_tensor(rng.normal(0, 0.01, nz + 3 * len(ps)))

        def markers(dz, basis=basis, nz=nz):
            bones = test.skeleton.offsets[1:].reshape(-1) + (basis @ dz[:nz]).numpy()
            skel = skeleton_with_bones(test.skeleton, bones.reshape(-1, 3))
            off = ps.offsets + dz[nz:].reshape(-1, 3).numpy()
            return torch.as_tensor(_markers(skel, off, ps, root, rot))

        diff = markers(dz) - markers(torch.zeros_like(dz))
        pred = (jac @ dz[:, None])[..., 0]
        assert torch.abs(diff - pred).max() < 1e-12


def _markers(skel, off, ps, root, rot) -> np.ndarray:
    pos, glob = ForwardKinematics(skel)(root, rot)
    mp, _ = ps.as_markerset(off).resolve(skel)(pos, glob)
    return mp.numpy()


def test_calibration_recovers_the_legs_and_upper_arms(setup):
    feat, prior, test = setup
    ps = load_physical_markerset("cmu41")
    rng = np.random.default_rng(0)
    true_off = ps.offsets  # placed as the set defines them (its guess is right on average)
    pos, _ = synthesize_markers(test, ps.as_markerset(true_off))
    pos += rng.normal(0, 0.0015, pos.shape)
    pos[rng.random(pos.shape[:2]) < 0.1] = np.nan
    cfg = ReconConfig(**yaml.safe_load((config_dir() / "recon" / "gn.yaml").read_text()))
    skel0, _ = template_skeleton(pos, ps.as_markerset())
    cal = calibrate(pos, ps, feat, prior, skel0, cfg)
    before = np.mean([bone_length_errors(skel0, test.skeleton)[k] for k in PINNED])
    errs = bone_length_errors(cal.skeleton, test.skeleton)
    after = np.mean([errs[k] for k in PINNED])
    print(
        f"\nthigh, shank, upper arm vs the reference: template {100 * before:.1f}%, calibrated "
        f"{100 * after:.1f}%; forearms {100 * errs['l_wrist']:.1f}%, {100 * errs['r_wrist']:.1f}%;"
        f" marker RMS {cal.rms_mm[0]:.1f} -> {cal.rms_mm[-1]:.1f} mm"
    )
    assert after < 0.03 and after < before / 2
    assert cal.rms_mm[-1] < 3.5  # the noise is 1.5 mm per coordinate: 2.6 mm RMS in 3D
    assert cal.rms_mm[-1] < cal.rms_mm[1] < cal.rms_mm[0]
    assert cal.offsets.shape == (41, 3) and set(cal.scales) == set(GROUPS)
    # a known body: only the offsets move
    fixed = calibrate(pos, ps, feat, prior, test.skeleton, cfg, rounds=1, joint_iter=5,
                      fit_bones=False)  # fmt: skip
    assert np.abs(fixed.skeleton.offsets - test.skeleton.offsets).max() < 1e-4
    assert fixed.rms_mm[-1] < 3.5
