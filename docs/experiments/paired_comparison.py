"""Paired per-clip comparisons of the priors in a paper sweep (docs/results.md, "Discussion").

Every prior reconstructs the same held-out clips, so differences are compared clip by clip:
fa against each other prior within a database, and whole against self per prior.

    python docs/experiments/paired_comparison.py runs/paper [sparse6|full18]
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

CATEGORIES = ("walking", "jumping", "punching", "golf")
PRIORS = ("fa", "ppca", "ksubspaces", "isotropic", "diag", "full")


def per_clip(root: Path, db: str, prior: str, markerset: str) -> dict[str, float]:
    """clip key -> mean rotation error (deg) over the four categories' jobs."""
    out = {}
    for cat in CATEGORIES:
        job = root / f"data.db={db},data={cat},markerset={markerset},prior={prior}"
        with open(job / "per_clip.csv") as f:
            out.update({r["clip"]: float(r["err_deg"]) for r in csv.DictReader(f)})
    return out


def main(root: str = "runs/paper", markerset: str = "sparse6") -> None:
    base = Path(root)
    for db in ("self", "whole"):
        fa = per_clip(base, db, "fa", markerset)
        for other in PRIORS[1:]:
            o = per_clip(base, db, other, markerset)
            d = np.array([fa[k] - o[k] for k in fa])
            print(
                f"{db:5s} fa - {other:10s}: mean {d.mean():+.2f} deg, median {np.median(d):+.2f},"
                f" fa lower on {(d < 0).sum()}/{len(d)} clips"
            )
    for prior in PRIORS:
        s, w = per_clip(base, "self", prior, markerset), per_clip(base, "whole", prior, markerset)
        d = np.array([w[k] - s[k] for k in s])
        print(
            f"whole - self {prior:10s}: mean {d.mean():+.2f} deg, median {np.median(d):+.2f},"
            f" whole lower on {(d < 0).sum()}/{len(d)} clips"
        )


if __name__ == "__main__":
    main(*sys.argv[1:])
