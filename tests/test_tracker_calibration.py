"""Tracker calibration (six 6-DoF trackers strapped off their joints) on a real clip (CMU
subject 03, the template body is subject 02's), and the body-proportions prior on the
catalog's subjects. The strapped readings come from a second generator written here with
scipy's Rotation (not `evaluation.corruption.strap_trackers`, which it is checked against)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.evaluation.calibrated import tpose_motion
from motionprior.evaluation.corruption import strap_trackers
from motionprior.evaluation.prior_cache import training_windows
from motionprior.features import PoseFeaturizer
from motionprior.priors import build_prior
from motionprior.recon.body_prior import TRACKER_GROUPS, fit_body_prior, group_lengths
from motionprior.recon.markers import load_markerset, synthesize_markers
from motionprior.recon.reconstructor import ReconConfig
from motionprior.recon.template import template_skeleton
from motionprior.recon.tracker_calibration import calibrate_trackers


@pytest.fixture(scope="module")
def setup(data_dir, tmp_path_factory):
    """A tiny fa prior on subject 02's ASF walks and two Bandai walks at 60 Hz (all 21 joints);
    subject 03's 03_01 held out (its first 2 s)."""
    cat = Catalog.read(data_dir)
    walks = cat.select(category="walking")
    cmu = [c for c in walks.clips if c.path.endswith(("02_01.amc", "02_02.amc", "03_01.amc"))]
    bandai = cat.select(category="walking", skeleton="bandai-bvh").clips[:2]
    motions = load_canonical(cat, cmu + bandai, 60, tmp_path_factory.mktemp("m"), progress=False)
    test = next(m for m, c in zip(motions, cmu + bandai, strict=True) if "03_01" in c.path)
    train = [m for m in motions if m is not test]
    feat = PoseFeaturizer.full(22)
    X = training_windows(train, feat, window=1, stride=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prior = build_prior("fa", n_components=8, latent_dim=4, max_iter=30, seed=0).fit(X)
    return feat, prior, test.slice(0, 120), [m.skeleton for m in train]


def strapped(motion, markerset, offsets, mount_rotvecs):
    """Second generator: readings of trackers at `offsets` (M, 3), rotated by `mount_rotvecs`."""
    pos, rot = synthesize_markers(motion, markerset)
    T, M = pos.shape[:2]
    out_p, out_r = np.empty_like(pos), np.empty_like(rot)
    for m in range(M):
        joint = Rotation.from_matrix(rot[:, m])
        out_p[:, m] = pos[:, m] + joint.apply(offsets[m])
        out_r[:, m] = (joint * Rotation.from_rotvec(mount_rotvecs[m])).as_matrix()
    return out_p, out_r


def test_strap_trackers_matches_scipy_generator(setup):
    _, _, motion, _ = setup
    ms = load_markerset("sparse6")
    rng = np.random.default_rng(3)
    off, rv = rng.normal(scale=0.03, size=(6, 3)), rng.normal(scale=0.3, size=(6, 3))
    p1, r1 = strapped(motion, ms, off, rv)
    p2, r2 = strap_trackers(
        *synthesize_markers(motion, ms), off, Rotation.from_rotvec(rv).as_matrix()
    )
    np.testing.assert_allclose(p1, p2, atol=1e-12)
    np.testing.assert_allclose(r1, r2, atol=1e-12)


def test_body_prior_on_catalog_subjects(setup):
    *_, skeletons = setup
    bp = fit_body_prior(skeletons)
    assert bp.subjects >= 2
    np.testing.assert_allclose(bp.proportions().sum(), 1.0)
    mean_body = bp.proportions()
    g = list(TRACKER_GROUPS).index("l_forearm")
    odd = mean_body.copy()
    odd[g] *= 1.5  # a forearm half again as long: far less likely
    assert bp.log_density(mean_body) > bp.log_density(odd) + 5
    # the scale prior at a subject's size reproduces the mean proportions
    base, _ = template_skeleton()
    size = 1.1 * group_lengths(base, TRACKER_GROUPS).sum()
    mean, prec = bp.scale_prior(base, size)
    L = mean * group_lengths(base, TRACKER_GROUPS)
    np.testing.assert_allclose(L / L.sum(), mean_body, rtol=1e-9)
    assert np.all(np.linalg.eigvalsh(prec) > 0)


def _calibrate(setup, offsets, rotvecs, tpose=True):
    feat, prior, motion, skeletons = setup
    ms = load_markerset("sparse6")
    pos, rot = strapped(motion, ms, offsets, rotvecs)
    frame = None
    if tpose:
        tm = tpose_motion(motion.skeleton, 70.0, motion.fps, np.random.default_rng(1), 0.0)
        tp, tr = strapped(tm, ms, offsets, rotvecs)
        frame = (tp[0], tr[0])
    initial, _ = template_skeleton(pos, ms)
    cal = calibrate_trackers(
        pos, rot, ms, feat, prior, initial, ReconConfig(), tpose=frame,
        body_prior=fit_body_prior(skeletons), rounds=2,
    )  # fmt: skip
    return cal, pos, rot, synthesize_markers(motion, ms)


def test_mounts_from_tpose_and_corrected_readings(setup):
    rng = np.random.default_rng(7)
    d = rng.normal(size=(6, 3))
    offsets = 0.04 * d / np.linalg.norm(d, axis=1, keepdims=True)
    axes = rng.normal(size=(6, 3))
    rotvecs = np.deg2rad(20) * axes / np.linalg.norm(axes, axis=1, keepdims=True)
    cal, pos, rot, (true_p, true_r) = _calibrate(setup, offsets, rotvecs)
    assert cal.mount_from_tpose
    err = Rotation.from_matrix(cal.mounts).inv() * Rotation.from_rotvec(rotvecs)
    # an exact T-pose: the mounts are exact up to the heading read from the wrists' line, which
    # the subject's arm bones (not exactly on the canonical X axis) tilt by ~1.2 deg here
    assert np.degrees(err.magnitude()).max() < 2.0
    cpos, crot = cal.correct(pos, rot)
    # the corrected readings are the joints' own, far closer than the raw ones (4 cm, 20 deg)
    ang = Rotation.from_matrix(crot.reshape(-1, 3, 3)).inv() * Rotation.from_matrix(
        true_r.reshape(-1, 3, 3)
    )
    assert np.degrees(ang.magnitude()).max() < 2.0
    # not asserted: the offsets. A 4 cm position offset trades against the pose (the pelvis
    # tracker's against the root position exactly) and the bones; measured here they are no
    # better than the set's guess (mean 4.1 cm vs 4.0 cm off): see docs/results.md
    assert np.isfinite(cpos).all()
    assert cal.rms_mm[-1] < cal.rms_mm[0]


def test_calibration_is_deterministic(setup):
    offsets = np.full((6, 3), 0.02)
    rotvecs = np.tile([0.0, 0.2, 0.1], (6, 1))
    a, *_ = _calibrate(setup, offsets, rotvecs, tpose=False)
    b, *_ = _calibrate(setup, offsets, rotvecs, tpose=False)
    # equal to round-off (measured: 8e-15 m; no clock, no random draw inside)
    np.testing.assert_allclose(a.skeleton.offsets, b.skeleton.offsets, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.offsets, b.offsets, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.mounts, b.mounts, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.rms_mm, b.rms_mm, rtol=1e-9)
    assert not np.allclose(a.mounts, np.eye(3))  # without a T-pose the mounts were estimated
