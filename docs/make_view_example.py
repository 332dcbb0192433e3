"""Make docs/img/view_example.png and docs/img/view_example.gif: reference vs reconstruction.

    python docs/make_view_example.py --reconstruct  # the README's: a real sparse6 reconstruction
    python docs/make_view_example.py REF.bvh REC.bvh [--markers markers.npz] [--frame N]
    python docs/make_view_example.py --demo        # a CMU walk and a perturbed copy of it

The PNG shows one frame (default: the one with the largest mean error), the reconstruction
coloured by per-joint position error over a grey ghost of the reference, from two views; the
GIF animates the same overlay for a few seconds (kept under 2 MB). --reconstruct holds out the
catalog's first CMU ASF walk (02_01) as a take (its BVH twin of the same trial goes too), fits
an fa prior (K=50, d=5) on the walking clips of every other take (cached under
runs/cache/priors), and reconstructs the clip's first 4 s at 120 Hz from its sparse6 markers
with recon=gn, as `make table3` does. In --demo mode the
"reconstruction" is the catalog's CMU 02_01 walk with the right arm swung and the left knee
bent by slowly varying angles, and the markers are sparse6 markers on the reference.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from motionprior.data.motion import Motion
from motionprior.viz import compare_positions, joint_positions, reference_vs_reconstruction
from motionprior.viz.animate import render

IMG = Path(__file__).resolve().parent / "img"
MAX_GIF_BYTES = 2_000_000


def demo_motions(data_root: Path | None) -> tuple[Motion, Motion, np.ndarray]:
    """(reference, perturbed copy, sparse6 markers (T, 6, 3)) from the catalog's CMU 02_01."""
    from motionprior.data.catalog import Catalog
    from motionprior.data.paths import default_data_root
    from motionprior.recon.markers import load_markerset, synthesize_markers

    cat = Catalog.read(data_root or default_data_root())
    clip = cat.select(skeleton="cmu-asf", category="walking").clips[0]
    ref = cat.load(clip, fps=30)
    ref.name = "CMU 02_01 walk"
    t = np.arange(ref.num_frames) / ref.fps
    rot = ref.local_rotations.copy()
    # errors that grow and shrink over the clip, as a reconstruction's might
    swing = 35.0 * np.sin(np.pi * t / t[-1]) ** 2  # right arm forward, 0 -> 35 -> 0 deg
    bend = 20.0 * np.sin(2 * np.pi * t / t[-1]) ** 2  # left knee, two bumps of 20 deg
    for joint, axis, deg in (("r_shoulder", "x", -swing), ("l_knee", "x", bend)):
        j = ref.skeleton.index(joint)
        rot[:, j] = Rotation.from_euler(axis, deg[:, None], degrees=True).as_matrix() @ rot[:, j]
    rec = replace(ref, local_rotations=rot, name="perturbed copy")
    markers, _ = synthesize_markers(ref, load_markerset("sparse6"))
    return ref, rec, markers


def held_out_split(walking) -> tuple:
    """(test clip, training clips): the first CMU ASF walk, and every walking clip of another
    take (the test clip's take may stand in two files, AMC and BVH: both are held out)."""
    test = walking.select(skeleton="cmu-asf").clips[0]
    return test, [c for c in walking.clips if c.take_id != test.take_id]


def reconstructed_motions(data_root: Path | None, seconds: float = 4.0):
    """(reference, sparse6 reconstruction, markers (T, 6, 3)) of the catalog's CMU 02_01 walk."""
    import yaml

    from motionprior.data.cache import load_canonical
    from motionprior.data.catalog import Catalog
    from motionprior.data.paths import config_dir, default_data_root
    from motionprior.evaluation.prior_cache import fit_or_load
    from motionprior.recon.markers import load_markerset, synthesize_markers
    from motionprior.recon.reconstructor import ReconConfig, Reconstructor, sequences_from_markers

    cat = Catalog.read(data_root or default_data_root())
    walking = cat.select(category="walking")
    test, train = held_out_split(walking)

    def load(clips):
        return load_canonical(cat, clips, 120, "runs/cache/motions", progress=False)

    prior_cfg = {"name": "fa", "n_components": 50, "latent_dim": 5, "max_iter": 50, "seed": 0}
    data_cfg = {"fps": 120, "window": 1, "stride": 4, "max_windows": 30000, "seed": 0}
    prior, feat, _ = fit_or_load(prior_cfg, train, load, data_cfg, "runs/cache/priors")
    ref = load([test])[0].slice(0, int(seconds * 120))
    ref.name = "CMU 02_01 walk, held out"
    ms = load_markerset("sparse6")
    recon = yaml.safe_load((config_dir() / "recon" / "gn.yaml").read_text())
    rec = Reconstructor(feat, prior, ms, ref.skeleton, ReconConfig(**recon))
    pos, rot = synthesize_markers(ref, ms)
    out = rec.reconstruct(sequences_from_markers([ref.skeleton], [pos], [rot]))
    result = replace(
        ref,
        local_rotations=out.local_rotations[0].detach().cpu().numpy(),
        root_positions=out.root_positions[0].detach().cpu().numpy(),
        name="fa prior, 6 markers",
    )
    return ref, result, pos


def file_motions(ref_path: str, rec_path: str, markers_path: str | None):
    from motionprior.cli.view import load_markers
    from motionprior.data.io import load_motion

    ref, rec = load_motion(ref_path), load_motion(rec_path)
    ref.name, rec.name = Path(ref_path).stem, Path(rec_path).stem
    markers = load_markers(markers_path) if markers_path else None
    return ref, rec, markers


def make(ref: Motion, rec: Motion, markers, out_dir: Path, frame: int | None, seconds: float):
    if abs(rec.fps - ref.fps) > 1e-6 * ref.fps:
        rec = rec.resample(ref.fps)
    cmp = compare_positions(ref, rec)
    for note in cmp.notes:
        print(f"note: {note}")
    t = cmp.frames
    ref, rec = ref.slice(0, t), rec.slice(0, t)
    if markers is not None:
        markers = markers[:t]
    mean_err = np.nanmean(cmp.errors, axis=1)
    f = int(np.nanargmax(mean_err)) if frame is None else frame
    if not 0 <= f < t:
        raise SystemExit(f"--frame {f} out of range (0 to {t - 1})")
    vmax = float(np.ceil(np.nanmax(cmp.errors) / 5) * 5)  # one scale for PNG and GIF
    fig = reference_vs_reconstruction(
        joint_positions(ref)[f],
        joint_positions(rec)[f],
        rec.skeleton.parents,
        cmp.errors[f],
        None if markers is None else markers[f],
        joint_names=rec.skeleton.joint_names,
        labels=(f"reference ({ref.name})", f"reconstruction ({rec.name})"),
        error_max=vmax,
        title=f"Reference vs reconstruction, frame {f} (t = {f / ref.fps:.2f} s)",
    )
    png = out_dir / "view_example.png"
    fig.savefig(png, dpi=110)
    print(f"wrote {png} ({png.stat().st_size / 1e3:.0f} kB)")

    # centre the GIF's window on the PNG's frame; shrink the frame rate until it fits 2 MB
    start = max(0.0, min(f / ref.fps - seconds / 2, ref.duration - seconds))
    gif = out_dir / "view_example.gif"
    for fps in (15, 12, 10, 8):
        info = render(
            [ref, rec],
            gif,
            layout="overlay",
            labels=["reference", "reconstruction"],
            errors=cmp.errors,
            markers=markers,
            fps=fps,
            start=start,
            max_seconds=seconds,
            size=(560, 420),
            error_max=vmax,
        )
        if gif.stat().st_size <= MAX_GIF_BYTES:
            break
    print(
        f"wrote {gif} ({info.frames} frames at {info.fps:g} fps, {gif.stat().st_size / 1e6:.2f} MB)"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("motions", nargs="*", metavar="BVH", help="reference and reconstruction")
    p.add_argument("--demo", action="store_true", help="perturb a catalog clip instead")
    p.add_argument("--reconstruct", action="store_true", help="reconstruct a held-out catalog clip")
    p.add_argument("--data", type=Path, help="data root for --demo (default $MOTIONPRIOR_DATA)")
    p.add_argument("--markers", help="NPZ with positions (T, M, 3) metres")
    p.add_argument("--frame", type=int, help="frame for the PNG (default: the worst one)")
    p.add_argument("--seconds", type=float, default=3.0, help="GIF length (default 3)")
    p.add_argument("--out-dir", type=Path, default=IMG, help=f"default {IMG}")
    args = p.parse_args(argv)
    modes = int(args.demo) + int(args.reconstruct) + int(bool(args.motions))
    if modes != 1 or (args.motions and len(args.motions) != 2):
        p.error("give REF.bvh REC.bvh, --reconstruct or --demo")
    args.out_dir.mkdir(parents=True, exist_ok=True)
    if args.reconstruct:
        ref, rec, markers = reconstructed_motions(args.data)
    elif args.demo:
        ref, rec, markers = demo_motions(args.data)
    else:
        ref, rec, markers = file_motions(*args.motions, args.markers)
    make(ref, rec, markers, args.out_dir, args.frame, args.seconds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
