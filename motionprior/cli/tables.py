"""`motionprior-tables SWEEP_DIR [--table 2|3] [--out DIR]`: Tables 2/3 as Markdown and CSV."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from motionprior.evaluation.tables import (
    PRIOR_ORDER,
    collect,
    missing_cells,
    robustness_table,
    tables,
)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="motionprior-tables", description=__doc__)
    p.add_argument("sweep_dir")
    p.add_argument(
        "--table",
        choices=["2", "3", "3-only"],
        default="3",
        help="2: full18; 3: full18, sparse6 and their ratio; 3-only: sparse6 alone",
    )
    p.add_argument(
        "--metric",
        default="err_deg",
        help="err_deg (default), err_deg_free, mpjpe_cm, mpjre_deg, jerk, root_cm",
    )
    p.add_argument("--robustness", action="store_true", help="a noise x occlusion sweep's table")
    p.add_argument(
        "--out", default=None, help="folder for the CSV/Markdown files (default SWEEP_DIR)"
    )
    args = p.parse_args(argv)
    jobs = collect(args.sweep_dir)
    if not jobs:
        print(
            f"motionprior-tables: no finished jobs (metrics.json) under {args.sweep_dir}",
            file=sys.stderr,
        )
        return 2
    out = Path(args.out or args.sweep_dir)
    out.mkdir(parents=True, exist_ok=True)
    if args.robustness:
        md, csv_text = robustness_table(jobs, args.metric)
        print(md)
        (out / "robustness.md").write_text(md + "\n")
        (out / "robustness.csv").write_text(csv_text)
        return 0
    for name, (md, csv_text) in tables(jobs, args.table, args.metric).items():
        print(md, end="\n\n")
        suffix = "" if args.metric == "err_deg" else f"_{args.metric}"
        (out / f"{name}{suffix}.md").write_text(md + "\n")
        (out / f"{name}{suffix}.csv").write_text(csv_text)
    markersets = {"2": ["full18"], "3": ["full18", "sparse6"], "3-only": ["sparse6"]}[args.table]
    priors = [p for p in PRIOR_ORDER if any(j["prior"] == p for j in jobs)]
    gaps = missing_cells(jobs, markersets, priors)
    if gaps:
        print(f"{len(gaps)} cells have no finished job yet, e.g. {gaps[0]}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
