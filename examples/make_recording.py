"""Write a marker recording (CSV, NPZ, C3D or TRC) from a catalog clip, as a capture system
would give it.

    python examples/make_recording.py --clip TMoCo__InverseKinematics/bvh/02_01 --out take.csv
    python examples/make_recording.py --clip ../shared/data/TMoCo__InverseKinematics/bvh/02_01.bvh \
        --out take.csv
    python examples/make_recording.py --category walking --index 3 --fps 30 --seconds 4 \
        --dropout 0.2 --burst 12 --out take.npz
    python examples/make_recording.py --clip <key> --markerset cmu41 --noise-cm 0.15 \
        --dropout 0.1 --burst 12 --out take.c3d      # skin markers, Z up in mm (or .trc)

--clip is a catalog key (the clip's path under the data root without its extension, as in
catalog.csv's `path` column and `motionprior-data info`) or the path of a file the catalog lists.
The clip is loaded as the catalog gives it (retargeted to the canonical body, resampled to
--fps), its --markerset markers synthesised (positions only unless --orientations; a
physical set's labels at the set's offsets, always positions only), and about
--dropout of the samples removed (NaN) in bursts of --burst frames per marker
(`motionprior.evaluation.corruption.burst_mask`). Hold the clip out of the prior you
reconstruct it with: `motionprior-reconstruct markers=take.csv reference=<the clip's file>`
holds out a catalog clip given as reference (or pass `train.exclude=[<key>]`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from motionprior.data.catalog import Catalog, Clip
from motionprior.data.io.recording import Recording, write_recording
from motionprior.data.paths import default_data_root
from motionprior.evaluation.corruption import burst_mask
from motionprior.recon.markers import load_markerset, synthesize_markers


def find_clip(catalog: Catalog, key_or_path: str) -> Clip:
    """The catalog clip with this key, or stored at this path (absolute, relative to the
    current folder, or relative to the data root, with its extension)."""
    clip = next((c for c in catalog.clips if c.key == key_or_path), None)
    if clip is not None:
        return clip
    path = Path(key_or_path).expanduser()
    rels = {path.as_posix()}
    try:
        rels.add(path.resolve().relative_to(Path(catalog.root).resolve()).as_posix())
    except ValueError:  # not under the data root
        pass
    clip = next((c for c in catalog.clips if c.path in rels), None)
    if clip is None:
        raise KeyError(
            f"--clip {key_or_path}: no such clip in the catalog at {catalog.root} (give a "
            "catalog key, e.g. TMoCo__InverseKinematics/bvh/02_01, or the path of a file it lists)"
        )
    return clip


def make_recording(
    catalog: Catalog,
    key: str,
    *,
    markerset: str = "sparse6",
    fps: float | None = None,
    seconds: float | None = None,
    dropout: float = 0.0,
    burst: int = 1,
    orientations: bool = False,
    noise_cm: float = 0.0,
    seed: int = 0,
) -> Recording:
    """The recording of catalog clip `key`: (T, M, 3) positions [and (T, M, 3, 3) rotations],
    NaN in bursts over about `dropout` of the samples (position and orientation together)."""
    clip = find_clip(catalog, key)
    motion = catalog.load(clip, fps=fps)
    if seconds:
        motion = motion.slice(0, max(1, int(round(seconds * motion.fps))))
    try:
        ms = load_markerset(markerset)
    except ValueError:  # a physical marker set (skin labels at the set's offsets)
        from motionprior.recon.physical_markers import load_physical_markerset

        ms = load_physical_markerset(markerset).as_markerset()
        orientations = False
    pos, rot = synthesize_markers(motion, ms)
    rng = np.random.default_rng(seed)
    if noise_cm:
        pos = pos + rng.normal(scale=noise_cm / 100.0, size=pos.shape)
    rot = rot if orientations else None
    if dropout:
        missing = burst_mask(pos.shape[0], pos.shape[1], dropout, burst, rng)
        pos[missing] = np.nan
        if rot is not None:
            rot[missing] = np.nan
    return Recording(pos, rot, ms.names, motion.fps)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(default_data_root()), help="data root (catalog.csv)")
    pick = ap.add_mutually_exclusive_group(required=True)
    pick.add_argument(
        "--clip", help="catalog key of the clip (its path without extension) or its file's path"
    )
    pick.add_argument("--category", help="take the --index-th clip of this category")
    ap.add_argument("--skeleton", help="with --category: only clips of this rig label")
    ap.add_argument("--index", type=int, default=0)
    ap.add_argument("--markerset", default="sparse6")
    ap.add_argument("--fps", type=float, default=None, help="resample (default: the clip's)")
    ap.add_argument("--seconds", type=float, default=None, help="only the first seconds")
    ap.add_argument("--dropout", type=float, default=0.0, help="fraction of samples missing")
    ap.add_argument("--burst", type=int, default=1, help="missing in bursts of this many frames")
    ap.add_argument("--orientations", action="store_true", help="also write quaternions")
    ap.add_argument("--noise-cm", type=float, default=0.0, help="position noise (std, cm)")
    ap.add_argument("--units", default="m", choices=["m", "cm", "mm"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True, help="output .csv, .npz, .c3d (Z up) or .trc")
    args = ap.parse_args(argv)
    try:
        cat = Catalog.read(args.data)
        if args.clip:
            key = find_clip(cat, args.clip).key
        else:
            clips = cat.select(category=args.category, skeleton=args.skeleton).clips
            if not 0 <= args.index < len(clips):
                raise KeyError(f"--index {args.index}: {len(clips)} clips match")
            key = clips[args.index].key
        rec = make_recording(
            cat,
            key,
            markerset=args.markerset,
            fps=args.fps,
            seconds=args.seconds,
            dropout=args.dropout,
            burst=args.burst,
            orientations=args.orientations,
            noise_cm=args.noise_cm,
            seed=args.seed,
        )
        suffix = Path(args.out).suffix.lower()
        if suffix == ".c3d":
            from motionprior.data.io.c3d import write_c3d

            path = write_c3d(rec, args.out, units="mm" if args.units == "m" else args.units)
        elif suffix == ".trc":
            from motionprior.data.io.trc import write_trc

            path = write_trc(rec, args.out, units="mm" if args.units == "m" else args.units)
        else:
            path = write_recording(rec, args.out, units=args.units)
    except (KeyError, ValueError, FileNotFoundError) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else str(e)
        print(f"make_recording: error: {msg}", file=sys.stderr)
        return 2
    clip = next(c for c in cat.clips if c.key == key)
    print(
        f"wrote {path}: {rec.num_frames} frames at {rec.fps:g} fps, {rec.num_markers} "
        f"{args.markerset} markers, {100 * rec.missing().mean():.1f}% of samples missing"
    )
    print(f"clip {key}  (file {Path(cat.root) / clip.path})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
