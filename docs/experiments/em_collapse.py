"""EM's collapse test at the tables' settings, and the cells it moved (docs/results.md, "The
isotropic and diag cells with EM's collapse test fixed").

    python docs/experiments/em_collapse.py spread isotropic,diag,fa,ppca
        every walking clip at 120 Hz, every 4th window, the 21-joint layout, K=50, reg_covar
        3e-2: per family, the smallest pre-floor spread of any component in any EM iteration
        (relative to the data's variance) and the re-seed warnings
    python docs/experiments/em_collapse.py cells runs/em_fix
        the sweep's Table 3 cells beside the previous ones (mean ± std where several seeds)
"""

from __future__ import annotations

import sys
import time
import warnings

from motionprior.data import canonical
from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.paths import default_data_root
from motionprior.evaluation.prior_cache import training_windows
from motionprior.evaluation.tables import PRIOR_NAMES, aggregate, collect, seed_values
from motionprior.features import PoseFeaturizer
from motionprior.priors import build_prior, em

#: docs/results.md Table 3 (sparse6) before the fix (commit 1d91341)
OLD = {
    ("fa", "self"): [6.71, 7.00, 11.03, 5.10],
    ("fa", "whole"): [6.26, 7.56, 9.44, 9.74],
    ("isotropic", "self"): [8.91, 9.55, 10.88, 9.40],
    ("isotropic", "whole"): [12.95, 12.23, 14.29, 18.56],
    ("diag", "self"): [7.40, 8.31, 11.01, 6.62],
    ("diag", "whole"): [7.23, 6.71, 8.18, 11.11],
}
CATS = ["walking", "jumping", "punching", "golf"]


def spread(names: str) -> None:
    cat = Catalog.read(default_data_root())
    clips = cat.select(category="walking").clips
    motions = load_canonical(cat, clips, 120, None, progress=False)
    X = training_windows(motions, PoseFeaturizer.full(len(canonical.JOINTS)), 1, 4)
    print("windows", tuple(X.shape))
    smallest: list[float] = []
    update = em.EMTemplate._update

    def recorded(self, stats, worst, X):
        s = self._raw_spread(stats, self._cached(em.F64, X.device))
        if s is not None:
            smallest.append(float((s / self._data_var).min()))
        return update(self, stats, worst, X)

    em.EMTemplate._update = recorded
    for name in names.split(","):
        smallest.clear()
        t = time.perf_counter()
        p = build_prior(name, n_components=50, latent_dim=5, reg_covar=3e-2, seed=0)
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            p.fit(X)
        reseeds = [str(x.message) for x in w if "re-seeded" in str(x.message)]
        print(
            f"{name}: {p.n_iter_} iterations, {time.perf_counter() - t:.0f} s, smallest spread "
            f"/ data variance {min(smallest):.3g}, re-seed warnings {len(reseeds)}"
        )


def cells(sweep: str) -> None:
    vals = seed_values(collect(sweep), "sparse6")
    agg = aggregate(vals)
    print("| Prior | Database | " + " | ".join(c.capitalize() for c in CATS) + " |")
    print("|---|---|" + "---:|" * 4)
    for p in ["isotropic", "diag", "fa"]:
        for db, label in [("self", "Self db"), ("whole", "Whole db")]:
            row = []
            for i, c in enumerate(CATS):
                v = vals.get((p, db, c))
                old = f"{OLD[(p, db)][i]:.2f}"
                if not v or 0 not in v:
                    row.append(f"{old} (not rerun)")
                    continue
                txt = f"{old} -> {v[0]:.2f}"
                cell = agg[(p, db, c)]
                if cell.n > 1:
                    txt += f" (seeds 0-{cell.n - 1}: {cell.mean:.2f} ± {cell.std:.2f})"
                row.append(txt)
            if any("->" in r for r in row):
                print(f"| {PRIOR_NAMES[p]} | {label} | " + " | ".join(row) + " |")


if __name__ == "__main__":
    {"spread": spread, "cells": cells}[sys.argv[1]](sys.argv[2])
