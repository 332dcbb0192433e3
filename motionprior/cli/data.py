"""`motionprior-data`: inspect the catalog, download CMU trials, set up rigs.

motionprior-data info [--root DIR] [--category C] [--skeleton S]
motionprior-data download cmu --trials 02_01,13_32 --out DIR
motionprior-data rig FILE                          # the detected joint map, as a conf/rig YAML
motionprior-data canonical FILE --out OUT.bvh      # any humanoid file on the canonical body
"""

from __future__ import annotations

import argparse
import sys

from motionprior.data import download
from motionprior.data.paths import default_data_root


def _info(args: argparse.Namespace) -> int:
    from motionprior.data.catalog import Catalog

    cat = Catalog.read(args.root, args.catalog).select(
        category=args.category, skeleton=args.skeleton
    )
    print(f"catalog: {cat.root} ({len(cat)} clips)\n")
    print(cat.summary())
    return 0


def _native(args: argparse.Namespace):
    """The file's motion in its rig's units, with the rig (pinned YAML, --rig, or detected)."""
    from motionprior.data.catalog import has_tpose_first_frame
    from motionprior.data.io import load_motion
    from motionprior.data.retarget import rig_for
    from motionprior.data.rigs import load_rig

    asf = getattr(args, "asf", None)
    first = load_motion(args.file, asf=asf)
    rig = load_rig(args.rig) if getattr(args, "rig", None) else rig_for(first)
    units = "auto" if rig.units in ("asf", "auto") else rig.units
    motion = load_motion(args.file, asf=asf, units=units)
    if has_tpose_first_frame(motion):  # a calibration pose glued on, as the catalog drops
        motion = motion.slice(1)
    return motion, rig


def _rig(args: argparse.Namespace) -> int:
    from motionprior.data.rigs import pinned_rig

    motion, rig = _native(args)
    pinned = pinned_rig(motion.skeleton)
    how = f"pinned in conf/rig/{pinned.name}.yaml" if pinned else "detected automatically"
    print(f"# joint map of {args.file} ({how}); pin it as conf/rig/<name>.yaml to override")
    print(rig.to_yaml(), end="")
    return 0


def _canonical(args: argparse.Namespace) -> int:
    from motionprior.data.io import save_bvh
    from motionprior.data.retarget import to_canonical

    motion, rig = _native(args)
    if args.fps:
        motion = motion.resample(args.fps)
    can = to_canonical(motion, rig)
    save_bvh(can, args.out)
    print(f"{args.file} -> {args.out}: {can.num_frames} frames at {can.fps:g} Hz, canonical body")
    return 0


def _download(args: argparse.Namespace) -> int:
    """Fetch, then add what is on disk to a catalog: the data root's when --out is inside it
    (the commands see the trials at once), else one in --out."""
    from pathlib import Path

    from motionprior.data.catalog_add import add_cmu_trials

    status = download.run(args)
    if status != 0 or args.dry_run or not Path(args.out).is_dir():
        return status
    out, root = Path(args.out).resolve(), Path(args.root).expanduser().resolve()
    csv_path = root / "catalog.csv" if out.is_relative_to(root) else out / "catalog.csv"
    added = add_cmu_trials(csv_path, out)
    print(
        f"added {len(added)} trials to {csv_path}"
        + ("" if csv_path.parent == root else f" (use data.root={csv_path.parent})")
    )
    return status


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="motionprior-data", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    def with_root(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--root", default=str(default_data_root()), help="data root ($MOTIONPRIOR_DATA)"
        )
        p.add_argument("--catalog", default=None, help="catalog CSV (default ROOT/catalog.csv)")

    p = sub.add_parser("info", help="clips, frames and seconds by category x skeleton")
    with_root(p)
    p.add_argument("--category", default=None)
    p.add_argument("--skeleton", default=None)
    p.set_defaults(func=_info)

    p = sub.add_parser(
        "download", help=download.HELP, description=download.DESCRIPTION, epilog=download.EPILOG
    )
    download.add_arguments(p)
    for action in p._actions:  # --out defaults to the data root's cmu/ folder
        if action.dest == "out":
            action.required, action.default = False, str(default_data_root() / "cmu")
            action.help = "destination: DIR/<subject>/ (default: DATA_ROOT/cmu)"
    p.add_argument(
        "--root",
        default=str(default_data_root()),
        help="data root whose catalog.csv gets the trials when --out is inside it (default "
        "$MOTIONPRIOR_DATA, else ~/.local/share/motionprior/data); else DIR/catalog.csv",
    )
    p.set_defaults(func=_download)

    p = sub.add_parser("rig", help="print the joint map of a motion file as a conf/rig YAML")
    p.add_argument("file")
    p.add_argument("--asf", default=None, help="the .asf of an .amc (default: beside it)")
    p.add_argument("--rig", default=None, help="a conf/rig label instead of detection")
    p.set_defaults(func=_rig)

    p = sub.add_parser("canonical", help="write a motion file on the canonical body (BVH)")
    p.add_argument("file")
    p.add_argument("--out", required=True, help="the BVH to write")
    p.add_argument("--asf", default=None, help="the .asf of an .amc (default: beside it)")
    p.add_argument("--rig", default=None, help="a conf/rig label instead of detection")
    p.add_argument("--fps", type=float, default=None, help="resample first (default: keep)")
    p.set_defaults(func=_canonical)
    return parser


def main(argv: list[str] | None = None) -> int:
    from motionprior.cli.overrides import hydra_style

    argv = hydra_style(sys.argv[1:] if argv is None else argv, {"--root", "--catalog"})
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (FileNotFoundError, KeyError, ValueError) as e:  # MotionFormatError too
        print(f"motionprior-data: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
