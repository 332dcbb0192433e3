"""`motionprior-data`: inspect the catalog, download CMU trials, set up rigs.

motionprior-data info [--root DIR] [--category C] [--skeleton S]
motionprior-data download cmu --trials 02_01,13_32 --out DIR
motionprior-data rest-pose FILE --frame N          # a rig's rest_pose block from a frame
motionprior-data calibrate-rig RIG [--root DIR]     # twist angles for conf/rig/RIG.yaml
"""

from __future__ import annotations

import argparse
import sys

import yaml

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


def _rest_pose(args: argparse.Namespace) -> int:
    from motionprior.data.io import load_motion
    from motionprior.data.rigs import rest_pose_from_frame

    m = load_motion(args.file)
    if not 0 <= args.frame < m.num_frames:
        print(f"frame {args.frame} out of range: {args.file} has {m.num_frames}", file=sys.stderr)
        return 2
    block = {"rest_pose": rest_pose_from_frame(m.local_rotations[args.frame], m.skeleton)}
    print(f"# frame {args.frame} of {args.file}")
    print(yaml.safe_dump(block, sort_keys=False, default_flow_style=None, width=120), end="")
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    from motionprior.data.catalog import Catalog
    from motionprior.data.retarget import calibrate_twist
    from motionprior.data.rigs import load_rig

    cat = Catalog.read(args.root, args.catalog)
    rigs = args.rig.split(",")
    clips = cat.select(skeleton=rigs).clips[: args.max_clips]
    if not clips:
        print(f"no clips of rig(s) {rigs} in {cat.root}", file=sys.stderr)
        return 2
    pairs = [(load_rig(c.skeleton), cat.load(c, retarget=False)) for c in clips]
    twist = calibrate_twist(pairs)
    print(f"# from {len(pairs)} clips of {', '.join(rigs)}: put this in conf/rig/<rig>.yaml")
    print(yaml.safe_dump({"twist": twist}, sort_keys=False), end="")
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

    p = sub.add_parser("rest-pose", help="print a rig's rest_pose block taken from one frame")
    p.add_argument("file")
    p.add_argument("--frame", type=int, default=0)
    p.set_defaults(func=_rest_pose)

    p = sub.add_parser("calibrate-rig", help="limb twist angles of a rig from its clips")
    with_root(p)
    p.add_argument(
        "rig", help="rig label(s), comma-separated to pool (e.g. neuron-bvh-59,neuron-bvh-60-ref)"
    )
    p.add_argument("--max-clips", type=int, default=60)
    p.set_defaults(func=_calibrate)
    return parser


def main(argv: list[str] | None = None) -> int:
    from motionprior.cli.overrides import hydra_style

    argv = hydra_style(sys.argv[1:] if argv is None else argv, {"--root", "--catalog"})
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (FileNotFoundError, KeyError, ValueError) as e:
        print(f"motionprior-data: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
