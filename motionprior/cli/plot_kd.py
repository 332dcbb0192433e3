"""`motionprior-plot-kd SWEEP_DIR`: error against K and d per prior, from `make sweep-kd`.

Writes `error_vs_K.png` (a panel per prior, a line per d) and `kd.csv` into SWEEP_DIR.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

from motionprior.evaluation.tables import PRIOR_NAMES, PRIOR_ORDER, collect, kd_series
from motionprior.viz import error_vs_k_panels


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
    panels: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    with open(out / "kd.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["prior", "latent_dim", "n_components", args.metric])
        order = sorted(series, key=lambda p: PRIOR_ORDER.index(p) if p in PRIOR_ORDER else 99)
        for prior in order:
            by_d = series[prior]
            lines = panels.setdefault(PRIOR_NAMES.get(prior, prior), {})
            for d, pts in sorted(by_d.items()):
                for k, e in pts:
                    w.writerow([prior, d, k, f"{e:.4f}"])
                ks = np.array([k for k, _ in pts], dtype=float)
                label = "no d" if prior == "isotropic" else f"d = {d}"
                lines.setdefault(label, (ks, np.array([e for _, e in pts])))  # isotropic: once
    fig = error_vs_k_panels(panels, "rotation error (deg per joint)")
    fig.savefig(out / "error_vs_K.png", dpi=120)
    print(f"wrote {out / 'error_vs_K.png'} and {out / 'kd.csv'} ({len(jobs)} jobs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
