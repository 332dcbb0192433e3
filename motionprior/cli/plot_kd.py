"""`motionprior-plot-kd SWEEP_DIR`: error against K and d per prior, from `make sweep-kd`.

Writes `error_vs_K.png` (one panel line per prior and d) and `kd.csv` into SWEEP_DIR.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

from motionprior.evaluation.tables import PRIOR_NAMES, collect, kd_series
from motionprior.viz import error_vs_parameter


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="motionprior-plot-kd", description=__doc__.split("\n")[0])
    p.add_argument("sweep_dir")
    p.add_argument("--metric", default="err_deg")
    args = p.parse_args(argv)
    jobs = collect(args.sweep_dir)
    if not jobs:
        print(f"motionprior-plot-kd: no finished jobs under {args.sweep_dir}", file=sys.stderr)
        return 2
    series = kd_series(jobs, args.metric)
    out = Path(args.sweep_dir)
    lines, xs = {}, None
    with open(out / "kd.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["prior", "latent_dim", "n_components", args.metric])
        for prior, by_d in series.items():
            for d, pts in sorted(by_d.items()):
                for k, e in pts:
                    w.writerow([prior, d, k, f"{e:.4f}"])
                ks = np.array([k for k, _ in pts], dtype=float)
                if xs is None or len(ks) > len(xs):
                    xs = ks
                label = PRIOR_NAMES.get(prior, prior) + ("" if prior == "isotropic" else f", d={d}")
                lines[label] = (ks, np.array([e for _, e in pts]))
    # every series on the common K grid (missing points as NaN)
    grid = {name: np.interp(xs, k, e, left=np.nan, right=np.nan) for name, (k, e) in lines.items()}
    fig = error_vs_parameter(
        xs, grid, "K (mixture components)", "rotation error (deg per joint)", logx=True
    )
    fig.savefig(out / "error_vs_K.png", dpi=120)
    print(f"wrote {out / 'error_vs_K.png'} and {out / 'kd.csv'} ({len(jobs)} jobs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
