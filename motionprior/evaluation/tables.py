"""Tables 2 and 3 in the paper's layout, from the metrics.json files of a sweep.

Rows: prior x database (Self db, Whole db); columns: the four categories. Table 2 is the error
with the full18 markerset, Table 3 with sparse6, and Table 3b the ratio e_sparse6 / e_full18.
The paper's eq. 17 (e_final = 1 - e / e_initial x 100) is garbled: as printed it gives neither
the percentages of its Table 3 nor a meaningful ratio, so we report the plain ratio instead.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from motionprior.evaluation.protocol import PAPER_CATEGORIES

PRIOR_ORDER = ["fa", "ppca", "ksubspaces", "isotropic", "diag", "full", "none"]
PRIOR_NAMES = {
    "fa": "Factor Analysis",
    "ppca": "Principal Component Analysis (PPCA)",
    "ksubspaces": "k-subspaces",
    "isotropic": "Isotropic",
    "diag": "Diagonal (extra)",
    "full": "Full covariance (extra)",
    "none": "No prior / IK (extra)",
}
DBS = [("self", "Self db"), ("whole", "Whole db")]


def collect(sweep_dir: str | Path) -> list[dict]:
    """Every finished job (a metrics.json) under `sweep_dir`."""
    out = []
    for path in sorted(Path(sweep_dir).rglob("metrics.json")):
        m = json.loads(path.read_text())
        out.append({**m["job"], "metrics": m, "dir": str(path.parent)})
    return out


def grid(jobs: list[dict], markerset: str, metric: str = "err_deg") -> dict:
    """{(prior, db, category): value} for one markerset (the last job wins on duplicates).

    A job the protocol could not run (too few training takes) is NaN: printed "n/a".
    """
    return {
        (j["prior"], j["db"], j["category"]): j["metrics"].get(metric, math.nan)
        for j in jobs
        if j["markerset"] == markerset
    }


def _fmt(v: float | None, fmt: str) -> str:
    if v is None:
        return "—"
    return "n/a" if math.isnan(v) else fmt.format(v)


def _rows(cells: dict, fmt: str) -> list[list[str]]:
    priors = [p for p in PRIOR_ORDER if any(k[0] == p for k in cells)]
    dbs = [(db, label) for db, label in DBS if any(k[1] == db for k in cells)]
    rows = []
    for p in priors:
        for db, label in dbs:
            vals = [cells.get((p, db, c)) for c in PAPER_CATEGORIES]
            rows.append([PRIOR_NAMES[p], label] + [_fmt(v, fmt) for v in vals])
    return rows


def markdown(title: str, rows: list[list[str]]) -> str:
    head = ["Prior", "Database", *[c.capitalize() for c in PAPER_CATEGORIES]]
    lines = [f"**{title}**", "", "| " + " | ".join(head) + " |", "|" + "---|" * 2 + "---:|" * 4]
    last = None
    for r in rows:
        name = r[0] if r[0] != last else ""
        last = r[0]
        lines.append("| " + " | ".join([name, *r[1:]]) + " |")
    return "\n".join(lines)


def to_csv(rows: list[list[str]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["prior", "db", *PAPER_CATEGORIES])
    w.writerows(rows)
    return buf.getvalue()


def tables(
    jobs: list[dict], which: str = "3", metric: str = "err_deg"
) -> dict[str, tuple[str, str]]:
    """name -> (markdown, csv) for Table 2 (full18), Table 3 (sparse6) and the ratio."""
    unit = {
        "err_deg": "degrees per joint angle per frame, 21 joints",
        "err_deg_free": "degrees per joint angle per frame, the joints without a marker",
        "err_cm": "cm per joint per frame",
        "mpjpe_cm": "MPJPE, cm",
        "mpjre_deg": "MPJRE, degrees",
        "jerk": "jitter: mean jerk at 60 Hz, m/s^3",
        "bone_dir_deg": "world-frame bone-direction error, degrees",
        "seg_deg": "observed segments' world orientation error, degrees",
    }.get(metric, metric)
    full, sparse = grid(jobs, "full18", metric), grid(jobs, "sparse6", metric)
    out = {}
    if which in ("2", "3"):  # "3-only": Table 3 without its full18 half
        rows = _rows(full, "{:.2f}")
        out["table2"] = (
            markdown(f"Table 2: reconstruction error with full18 markers ({unit})", rows),
            to_csv(rows),
        )
    if which in ("3", "3-only"):
        rows = _rows(sparse, "{:.2f}")
        out["table3"] = (
            markdown(f"Table 3: reconstruction error with sparse6 markers ({unit})", rows),
            to_csv(rows),
        )
    if which == "3":
        ratio = {k: v / full[k] for k, v in sparse.items() if full.get(k)}  # NaN stays n/a
        rows = _rows(ratio, "{:.2f}")
        out["table3_ratio"] = (
            markdown(
                "Table 3b: e_sparse6 / e_full18 (the paper's eq. 17, garbled in print, as a ratio)",
                rows,
            ),
            to_csv(rows),
        )
    return out


def missing_cells(jobs: list[dict], markersets: list[str], priors: list[str]) -> list[tuple]:
    """The cells of the databases the sweep ran (a self-only sweep has no whole cells)."""
    have = {(j["prior"], j["db"], j["category"], j["markerset"]) for j in jobs}
    dbs = [db for db, _ in DBS if any(j["db"] == db for j in jobs)]
    return [
        (p, db, c, ms)
        for ms in markersets
        for p in priors
        for db in dbs
        for c in PAPER_CATEGORIES
        if (p, db, c, ms) not in have
    ]


def robustness_table(jobs: list[dict], metric: str = "err_deg") -> tuple[str, str]:
    """Rows: priors; columns: (noise, occlusion) settings of a robustness sweep."""
    settings = sorted({(j["noise_cm"], j["dropout"]) for j in jobs})
    priors = [p for p in PRIOR_ORDER if any(j["prior"] == p for j in jobs)]
    cells = {
        (j["prior"], j["noise_cm"], j["dropout"]): j["metrics"].get(metric, math.nan) for j in jobs
    }
    head = ["Prior"] + [f"noise {n:g} cm/deg, {100 * d:g}% missing" for n, d in settings]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * len(settings)]
    rows = []
    for p in priors:
        vals = [cells.get((p, n, d)) for n, d in settings]
        row = [PRIOR_NAMES[p]] + [_fmt(v, "{:.2f}") for v in vals]
        rows.append(row)
        lines.append("| " + " | ".join(row) + " |")
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["prior"] + [f"noise={n:g},missing={d:g}" for n, d in settings])
    w.writerows(rows)
    return "\n".join(lines), buf.getvalue()


def kd_series(jobs: list[dict], metric: str = "err_deg") -> dict[str, dict]:
    """prior -> {"K": {d: (Ks, errs)}, ...} from a sweep over n_components and latent_dim."""
    out: dict[str, dict] = {}
    for j in jobs:
        p = j["prior"]
        out.setdefault(p, {}).setdefault(j["latent_dim"], []).append(
            (j["n_components"], j["metrics"][metric])
        )
    return {p: {d: sorted(v) for d, v in by_d.items()} for p, by_d in out.items()}
