"""Subject calibration on synthetic physical-marker takes made from real clips (item "Real
captures" of the issue list): how close does calibrating from a C3D of skin markers, with no
reference skeleton, come to reconstructing from exact joint markers with the reference body?

    python docs/experiments/calibration.py            # 5 held-out walks, ~10 min on 2 cores
    python docs/experiments/calibration.py --clips 2 --seconds 4

Per held-out walk (two CMU subject-03 ASF walks and three CMU cgspeed BVH walks; subject 02's
body is the template, so these are other people), at 60 Hz, the first `--seconds`:

* Synthetic take (labelled synthetic: the ground truth is needed): cmu41 skin markers on the
  clip's own (reference) body, at the marker set's offsets (2-8 cm off their joints, mid-
  segment markers further; `--placement-sd` moves each by N(0, sd) per axis, as real
  placement differs from the set's guess), 1.5 mm Gaussian noise per coordinate, 10% of
  samples missing in bursts of 12 frames; written Z up in mm by `write_c3d` and read back by
  `read_marker_file`.
* Calibrated: the template body scaled to the markers, then `calibrate` on the first 120
  frames (2 s), then the whole take reconstructed (streaming, recon=gn) on the 41 labels with
  the calibrated body and offsets; and again as virtual sparse6 derived from the clusters.
* Baselines, with the reference skeleton (the oracle the paper's protocol uses): exact full18
  and sparse6 joint markers (positions and orientations, no noise, none missing).

Printed per clip and on average: joint rotation error (deg, moving joints) and joint position
error (cm; each reconstruction's joints from its own body), and bone-length error of the
template and of the calibrated body against the reference (all bones, and the limb bones
markers identify: thigh, shank, upper arm, forearm; the others are discussed in the README).
The prior: fa, K=50, d=5 on the catalog's other walking clips at 60 Hz.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch
import yaml

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from motionprior.data import canonical  # noqa: E402
from motionprior.data.cache import load_canonical  # noqa: E402
from motionprior.data.catalog import Catalog  # noqa: E402
from motionprior.data.io.c3d import write_c3d  # noqa: E402
from motionprior.data.io.marker_files import read_marker_file  # noqa: E402
from motionprior.data.io.recording import Recording  # noqa: E402
from motionprior.data.paths import config_dir  # noqa: E402
from motionprior.evaluation.corruption import burst_mask  # noqa: E402
from motionprior.evaluation.metrics import sequence_errors  # noqa: E402
from motionprior.evaluation.prior_cache import training_windows  # noqa: E402
from motionprior.features import PoseFeaturizer  # noqa: E402
from motionprior.priors import build_prior  # noqa: E402
from motionprior.recon.calibration import bone_length_errors, calibrate  # noqa: E402
from motionprior.recon.markers import load_markerset, synthesize_markers  # noqa: E402
from motionprior.recon.physical_markers import load_physical_markerset  # noqa: E402
from motionprior.recon.reconstructor import ReconConfig, Reconstructor  # noqa: E402
from motionprior.recon.template import template_skeleton  # noqa: E402
from motionprior.reconstruct import reconstruct_frames  # noqa: E402

FPS = 60
LIMBS = ("l_knee", "r_knee", "l_ankle", "r_ankle", "l_elbow", "r_elbow", "l_wrist", "r_wrist")
TEST = (
    "cyun9601__CMU-MOCAP-Data/data/CMU/asfamc/subjects/03/03_01",
    "cyun9601__CMU-MOCAP-Data/data/CMU/asfamc/subjects/03/03_03",
    "Arcadia-Liu__Real-Motion-Capture-Data-to-Cartoon/Assets/Artworks/Animations/BVH_Motions/"
    "HappyStartWalk_1",
    "Arcadia-Liu__Real-Motion-Capture-Data-to-Cartoon/Assets/Artworks/Animations/BVH_Motions/"
    "HappyStartWalk_2",
    "Arcadia-Liu__Real-Motion-Capture-Data-to-Cartoon/Assets/Artworks/Animations/BVH_Motions/"
    "HappyStartWalk_3",
)


def errors(ref, local, root, skeleton, moving) -> tuple[float, float, np.ndarray]:
    """(rotation error deg over the moving joints, position error cm, (J,) rotation errors)."""
    e = sequence_errors(ref, local, root, skeleton)
    return float(e.rot_deg[:, moving].mean()), float(e.pos_cm.mean()), e.rot_deg.mean(0)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clips", type=int, default=len(TEST))
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--calibration-frames", type=int, default=120)
    ap.add_argument("--components", type=int, default=50)
    ap.add_argument("--placement-sd", type=float, default=0.0, help="metres per axis")
    ap.add_argument("--sigma-offset", type=float, default=0.002, help="calibration's offset sd")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    t_start = time.time()
    cat = Catalog.read(REPO.parent / "shared" / "data")
    cache = REPO / "runs" / "cache" / "motions"
    tests = [next(c for c in cat.clips if c.key == k) for k in TEST[: args.clips]]
    takes = {c.take_id for c in tests}
    train = [c for c in cat.select(category="walking").clips if c.take_id not in takes]
    motions = load_canonical(cat, train, FPS, cache, progress=False)
    feat = PoseFeaturizer.fit(motions)
    X = training_windows(motions, feat, window=1, stride=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prior = build_prior("fa", n_components=args.components, latent_dim=5, seed=0).fit(X)
    print(
        f"prior: fa K={args.components} d=5 on {X.shape[0]} windows of {len(train)} walks; "
        f"marker placement sd {100 * args.placement_sd:g} cm"
    )
    cfg = ReconConfig(**yaml.safe_load((config_dir() / "recon" / "gn.yaml").read_text()))
    ps = load_physical_markerset("cmu41")
    full18, sparse6 = load_markerset("full18"), load_markerset("sparse6")
    moving = list(feat.moving)
    rows = []
    tmp = Path(tempfile.mkdtemp())
    for i, clip in enumerate(tests):
        ref = load_canonical(cat, [clip], FPS, cache, progress=False)[0]
        ref = ref.slice(0, min(ref.num_frames, int(args.seconds * FPS)))
        T = ref.num_frames
        rng = np.random.default_rng(i)
        # -- the synthetic take: skin markers on the reference body, noisy, with gaps
        true_off = ps.offsets + rng.normal(0, args.placement_sd, ps.offsets.shape)
        pos, _ = synthesize_markers(ref, ps.as_markerset(true_off))
        pos += rng.normal(0, 0.0015, pos.shape)
        pos[burst_mask(T, len(ps), 0.1, 12, rng)] = np.nan
        path = write_c3d(Recording(pos, None, ps.labels, FPS), tmp / f"take{i}.c3d")
        rec, _ = ps.match(read_marker_file(path))
        # -- calibrated, no reference skeleton
        t0 = time.time()
        skel0, _ = template_skeleton(rec.positions, ps.as_markerset())
        n = args.calibration_frames
        cal = calibrate(
            rec.positions[:n], ps, feat, prior, skel0, cfg, sigma_offset=args.sigma_offset
        )
        t_cal = time.time() - t0
        r = Reconstructor(feat, prior, ps.as_markerset(cal.offsets), cal.skeleton, cfg)
        local, root, _, _ = reconstruct_frames(r, cal.skeleton, rec.positions, None, False)
        phys = errors(ref, local, root, cal.skeleton, moving)
        virt = ps.virtual_recording(rec, "sparse6", cal.offsets)
        r = Reconstructor(feat, prior, sparse6, cal.skeleton, cfg)
        local, root, _, _ = reconstruct_frames(
            r, cal.skeleton, virt.positions, virt.rotations, False
        )
        virt_err = errors(ref, local, root, cal.skeleton, moving)
        # -- baselines: the same skin markers with the true body and offsets (what calibration
        # could reach at best), and exact joint markers, both on the reference skeleton
        r = Reconstructor(feat, prior, ps.as_markerset(true_off), ref.skeleton, cfg)
        local, root, _, _ = reconstruct_frames(r, ref.skeleton, rec.positions, None, False)
        oracle = errors(ref, local, root, ref.skeleton, moving)
        base = {}
        for ms in (full18, sparse6):
            p, R = synthesize_markers(ref, ms)
            r = Reconstructor(feat, prior, ms, ref.skeleton, cfg)
            local, root, _, _ = reconstruct_frames(r, ref.skeleton, p, R, False)
            base[ms.name] = errors(ref, local, root, ref.skeleton, moving)
        e_t = bone_length_errors(skel0, ref.skeleton)
        e_c = bone_length_errors(cal.skeleton, ref.skeleton)
        row = {
            "clip": clip.key.split("/")[-1],
            "frames": T,
            "phys": phys,
            "virt": virt_err,
            "oracle": oracle,
            "full18": base["full18"],
            "sparse6": base["sparse6"],
            "bones_t": np.mean(list(e_t.values())),
            "bones_c": np.mean(list(e_c.values())),
            "limbs_t": np.mean([e_t[k] for k in LIMBS]),
            "limbs_c": np.mean([e_c[k] for k in LIMBS]),
            "rms": (cal.rms_mm[0], cal.rms_mm[-1]),
            "t_cal": t_cal,
            "per_bone": e_c,
        }
        rows.append(row)
        print(
            f"{row['clip']:>18s} {T:4d} fr | cmu41 calibrated {phys[0]:5.2f} deg {phys[1]:5.2f} cm"
            f" | virtual sparse6 {virt_err[0]:5.2f} deg {virt_err[1]:5.2f} cm | cmu41 true body "
            f"{oracle[0]:5.2f} deg {oracle[1]:5.2f} cm | exact full18 "
            f"{base['full18'][0]:5.2f} deg {base['full18'][1]:5.2f} cm, sparse6 "
            f"{base['sparse6'][0]:5.2f} deg {base['sparse6'][1]:5.2f} cm | bones: template "
            f"{100 * row['bones_t']:4.1f}% -> {100 * row['bones_c']:4.1f}%, limbs "
            f"{100 * row['limbs_t']:4.1f}% -> {100 * row['limbs_c']:4.1f}% | marker RMS "
            f"{row['rms'][0]:.1f} -> {row['rms'][1]:.1f} mm, calibration {t_cal:.1f} s",
            flush=True,
        )

    def mean(key, k=None):
        return np.mean([r[key] if k is None else r[key][k] for r in rows])

    print(f"\nmean over {len(rows)} clips (joint rotation error deg / joint position error cm):")
    print(
        f"  cmu41 skin markers, calibrated body (no skeleton=): {mean('phys', 0):.2f} / "
        f"{mean('phys', 1):.2f}"
    )
    print(
        f"  virtual sparse6 from the clusters, calibrated body: {mean('virt', 0):.2f} / "
        f"{mean('virt', 1):.2f}"
    )
    print(
        f"  cmu41 skin markers, true body and offsets:         {mean('oracle', 0):.2f} / "
        f"{mean('oracle', 1):.2f}"
    )
    print(
        f"  exact full18 joint markers, reference skeleton:    {mean('full18', 0):.2f} / "
        f"{mean('full18', 1):.2f}"
    )
    print(
        f"  exact sparse6 joint markers, reference skeleton:   {mean('sparse6', 0):.2f} / "
        f"{mean('sparse6', 1):.2f}"
    )
    print(
        f"bone-length error vs the reference: all {len(rows[0]['per_bone'])} bones: template "
        f"{100 * mean('bones_t'):.1f}%, calibrated {100 * mean('bones_c'):.1f}%; limb bones "
        f"({', '.join(LIMBS)}): template {100 * mean('limbs_t'):.1f}%, calibrated "
        f"{100 * mean('limbs_c'):.1f}%"
    )
    names = [n for n in canonical.JOINTS if all(n in r["per_bone"] for r in rows)]
    print(
        "calibrated error per bone (mean over clips): "
        + ", ".join(f"{n} {100 * np.mean([r['per_bone'][n] for r in rows]):.1f}%" for n in names)
    )
    per_joint = np.mean([r["phys"][2] for r in rows], axis=0)
    print("cmu41 calibrated, rotation error per joint (deg): " + ", ".join(
        f"{canonical.JOINTS[j]} {per_joint[j]:.1f}" for j in moving
    ))  # fmt: skip
    per_joint = np.mean([r["oracle"][2] for r in rows], axis=0)
    print("cmu41 true body, rotation error per joint (deg): " + ", ".join(
        f"{canonical.JOINTS[j]} {per_joint[j]:.1f}" for j in moving
    ))  # fmt: skip
    print(f"({time.time() - t_start:.0f} s)")


if __name__ == "__main__":
    main()
