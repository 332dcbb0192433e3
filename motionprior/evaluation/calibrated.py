"""`eval.skeleton=calibrated`: the solver gets the body and tracker mountings a calibration
estimates from the clip's first seconds (and a T-pose frame), not the subject's skeleton.

The honest protocol for 6-DoF trackers: each held-out clip's trackers are strapped off their
joints at random offsets and rotations (`eval.mount_cm`, `eval.mount_deg`; drawn per clip from
the job's seed, unknown to the solver), noise and gaps are added as in the oracle jobs, and
the body, offsets and mountings are calibrated on the first `eval.calibration_seconds` of the
clip (plus, with `eval.tpose=true`, one frame of the subject standing in the canonical T-pose
with the same trackers, as a user is asked to do). The proportions prior is fitted on the
fold's training clips' subjects only. The corrected readings and the calibrated body go to the
solver; errors are measured against the reference as usual (joint positions on the
calibrated body).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf
from scipy.spatial.transform import Rotation

from motionprior.data.files import atomic_write
from motionprior.data.motion import Motion
from motionprior.data.skeleton import Skeleton
from motionprior.evaluation.corruption import corrupt_markers, random_mounts, strap_trackers
from motionprior.features import PoseFeaturizer
from motionprior.recon.body_prior import BodyPrior, fit_body_prior
from motionprior.recon.calibration import bone_length_errors
from motionprior.recon.config import ReconConfig
from motionprior.recon.markers import Markerset, synthesize_markers
from motionprior.recon.template import template_skeleton
from motionprior.recon.tracker_calibration import TrackerCalibration, calibrate_trackers


def tpose_motion(
    skeleton: Skeleton, heading_deg: float, fps: float, rng: np.random.Generator, sd_deg: float
) -> Motion:
    """One frame of `skeleton` in the canonical T-pose, turned `heading_deg` about Y, the
    pelvis at its standing height, each joint off the T-pose by a random rotation of about
    `sd_deg` (nobody stands in the exact T-pose)."""
    J = skeleton.num_joints
    wobble = rng.normal(scale=np.deg2rad(sd_deg) / np.sqrt(3), size=(J, 3))
    local = Rotation.from_rotvec(wobble).as_matrix()[None]
    local[0, 0] = Rotation.from_euler("y", heading_deg, degrees=True).as_matrix() @ local[0, 0]
    leg = sum(np.linalg.norm(skeleton.offsets[skeleton.index(n)]) for n in ("l_knee", "l_ankle"))
    root = np.array([[0.3, leg + 0.08, -0.2]])
    return Motion("tpose", fps, skeleton, root, local)


def calibrated_input(
    reference: Motion,
    markerset: Markerset,
    featurizer: PoseFeaturizer,
    prior: torch.nn.Module | None,
    body_prior: BodyPrior | None,
    recon: ReconConfig,
    rng: np.random.Generator,
    *,
    mount_cm: float,
    mount_deg: float,
    noise_cm: float,
    noise_deg: float,
    dropout: float,
    burst_frames: int,
    calibration_seconds: float,
    tpose: bool,
) -> tuple[np.ndarray, np.ndarray, TrackerCalibration]:
    """Strapped, corrupted tracker readings of `reference`, calibrated: the corrected (T, M, 3)
    positions and (T, M, 3, 3) rotations, and the calibration (its skeleton: the body)."""
    M = len(markerset)
    offsets, mounts = random_mounts(M, mount_cm, mount_deg, rng)
    pos, rot = synthesize_markers(reference, markerset)
    pos, rot = strap_trackers(pos, rot, offsets, mounts)
    pos, rot = corrupt_markers(
        pos,
        rot,
        noise_cm=noise_cm,
        noise_deg=noise_deg,
        dropout=dropout,
        burst_frames=burst_frames,
        rng=rng,
    )
    frame = None
    if tpose:
        heading = float(rng.uniform(-180, 180))
        tm = tpose_motion(reference.skeleton, heading, reference.fps, rng, TPOSE_SD_DEG)
        tp, tr = strap_trackers(*synthesize_markers(tm, markerset), offsets, mounts)
        tp, tr = corrupt_markers(tp, tr, noise_cm=noise_cm, noise_deg=noise_deg, rng=rng)
        frame = (tp[0], tr[0])
    n = max(2, int(round(calibration_seconds * reference.fps)))
    initial, _ = template_skeleton(pos[:n], markerset)
    cal = calibrate_trackers(
        pos[:n],
        rot[:n],
        markerset,
        featurizer,
        prior,
        initial,
        recon,
        tpose=frame,
        body_prior=body_prior,
    )
    cpos, crot = cal.correct(pos, rot)
    return cpos, crot, cal


def calibrated_item(cfg, reference, markerset, featurizer, prior, split, load, rng, out=None):
    """`calibrated_input` for one held-out clip of a job (`cfg.eval.*`); the proportions prior
    is fitted on the fold's training clips' subjects (cached per fold). Returns positions,
    rotations and the calibrated body; with `out` (the run directory), the clip's calibration
    (bone lengths, offsets, mountings, residuals, limb-bone errors) goes into
    `out/calibration.json`, keyed by clip."""
    key = ("body_prior", split.fold)
    if key not in _FOLD_PRIORS:
        _FOLD_PRIORS.clear()
        _FOLD_PRIORS[key] = fit_body_prior([m.skeleton for m in load(split.train)])
    ev = cfg.eval
    pos, rot, cal = calibrated_input(
        reference,
        markerset,
        featurizer,
        prior,
        _FOLD_PRIORS[key],
        ReconConfig(**OmegaConf.to_container(cfg.recon, resolve=True)),
        rng,
        mount_cm=float(ev.mount_cm),
        mount_deg=float(ev.mount_deg),
        noise_cm=float(ev.noise_cm),
        noise_deg=float(ev.noise_deg),
        dropout=float(ev.dropout),
        burst_frames=int(ev.burst_frames),
        calibration_seconds=float(ev.calibration_seconds),
        tpose=bool(ev.tpose),
    )
    errs = bone_length_errors(cal.skeleton, reference.skeleton)
    limbs = [errs[n] for n in LIMB_BONES]
    print(
        f"  calibrated {reference.name}: residual {cal.rms_mm[0]:.1f} -> {cal.rms_mm[-1]:.1f} mm, "
        f"{cal.rms_deg[0]:.1f} -> {cal.rms_deg[-1]:.1f} deg; limb bones off by "
        f"{100 * np.mean(limbs):.1f}% mean, {100 * np.max(limbs):.1f}% max",
        flush=True,
    )
    if out is not None:
        path = Path(out) / "calibration.json"
        done = json.loads(path.read_text()) if path.exists() else {}
        done[reference.name] = {
            **cal.as_dict(),
            "limb_bone_errors": {n: errs[n] for n in LIMB_BONES},
        }
        atomic_write(path, json.dumps(done, indent=1))
    return pos, rot, cal.skeleton


_FOLD_PRIORS: dict = {}
#: how far (deg, per joint) the evaluation's T-pose frame is off the exact T-pose
TPOSE_SD_DEG = 2.0
#: the bones whose lengths the must-show compares (thigh, shank, upper arm, forearm)
LIMB_BONES = ("l_knee", "r_knee", "l_ankle", "r_ankle", "l_elbow", "r_elbow", "l_wrist", "r_wrist")
