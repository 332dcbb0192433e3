"""Tables 2 and 3 in the paper's layout, from the metrics.json files of a sweep.

Rows: prior x database (Self db, Whole db); columns: the four categories. Table 2 is the error
with the full18 markerset, Table 3 with sparse6, and Table 3b the ratio e_sparse6 / e_full18.
The paper's eq. 17 (e_final = 1 - e / e_initial x 100) is garbled: as printed it gives neither
the percentages of its Table 3 nor a meaningful ratio, so we report the plain ratio instead.

Seeds: a sweep over prior.seed (`make table3 SEEDS=3`) has several jobs per cell, one per EM
seed; the cell is their mean, printed "mean ± sample std (ddof 1) over the seeds" (the ratio:
per seed, then the same). Jobs of one cell with the same seed count once (the last wins).
"""

from __future__ import annotations

import csv
import io
import json
import math
import statistics
from dataclasses import dataclass
from pathlib import Path

from omegaconf import OmegaConf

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


def _job_seed(job_dir: Path) -> int:
    """The EM seed (prior.seed) of a job, from the config.yaml it wrote (0 when absent)."""
    path = job_dir / "config.yaml"
    if not path.exists():
        return 0
    prior = OmegaConf.load(path).get("prior") or {}
    return int(prior.get("seed", 0) or 0)


def collect(sweep_dir: str | Path) -> list[dict]:
    """Every finished job (a metrics.json) under `sweep_dir`, with its EM `seed`."""
    out = []
    for path in sorted(Path(sweep_dir).rglob("metrics.json")):
        m = json.loads(path.read_text())
        seed = m["job"].get("seed", _job_seed(path.parent))
        out.append({**m["job"], "seed": seed, "metrics": m, "dir": str(path.parent)})
    return out


@dataclass(frozen=True)
class Cell:
    """One table cell over EM seeds: mean, sample std (NaN for one seed) and the seed count."""

    mean: float
    std: float
    n: int

    @classmethod
    def of(cls, values: list[float]) -> Cell:
        if any(math.isnan(v) for v in values):  # a cell the protocol cannot fill: n/a
            return cls(math.nan, math.nan, len(values))
        std = statistics.stdev(values) if len(values) > 1 else math.nan
        return cls(statistics.fmean(values), std, len(values))


def seed_values(jobs: list[dict], markerset: str, metric: str = "err_deg") -> dict:
    """{(prior, db, category): {seed: value}} for one markerset (one value per seed: the last
    job wins). A job the protocol could not run (too few training takes) is NaN."""
    out: dict = {}
    for j in jobs:
        if j["markerset"] == markerset:
            cell = out.setdefault((j["prior"], j["db"], j["category"]), {})
            cell[j.get("seed", 0)] = j["metrics"].get(metric, math.nan)
    return out


def aggregate(values: dict) -> dict:
    """{cell: Cell} from seed_values' {cell: {seed: value}}."""
    return {k: Cell.of(list(v.values())) for k, v in values.items()}


def grid(jobs: list[dict], markerset: str, metric: str = "err_deg") -> dict:
    """{(prior, db, category): mean over seeds} for one markerset; NaN prints "n/a"."""
    return {k: c.mean for k, c in aggregate(seed_values(jobs, markerset, metric)).items()}


def _fmt(v: float | Cell | None, fmt: str) -> str:
    if v is None:
        return "—"
    if isinstance(v, Cell):
        if math.isnan(v.mean) or v.n == 1:
            return _fmt(v.mean, fmt)
        return f"{fmt.format(v.mean)} ± {v.std:.3f}"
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


def to_csv(rows: list[list[str]], cells: dict | None = None) -> str:
    """The rows as CSV; with `cells` ({key: Cell}) of several seeds, the categories' means and
    then their stds and seed counts as numbers (not the "±" strings)."""
    buf = io.StringIO()
    w = csv.writer(buf)
    if not cells or all(c.n == 1 for c in cells.values()):
        w.writerow(["prior", "db", *PAPER_CATEGORIES])
        w.writerows(rows)
        return buf.getvalue()
    w.writerow(
        ["prior", "db", *PAPER_CATEGORIES]
        + [f"{c}_std" for c in PAPER_CATEGORIES]
        + [f"{c}_seeds" for c in PAPER_CATEGORIES]
    )
    priors = [p for p in PRIOR_ORDER if any(k[0] == p for k in cells)]
    dbs = [(db, label) for db, label in DBS if any(k[1] == db for k in cells)]
    for p in priors:
        for db, label in dbs:
            got = [cells.get((p, db, c)) for c in PAPER_CATEGORIES]
            w.writerow(
                [PRIOR_NAMES[p], label]
                + ["" if c is None else repr(c.mean) for c in got]
                + ["" if c is None else repr(c.std) for c in got]
                + ["" if c is None else c.n for c in got]
            )
    return buf.getvalue()


def _seed_note(cells: dict) -> str:
    counts = sorted({c.n for c in cells.values()})
    if counts == [1] or not counts:
        return ""
    n = "/".join(map(str, counts))
    return f" — mean ± sample std over {n} EM seeds (prior.seed)"


def tables(
    jobs: list[dict], which: str = "3", metric: str = "err_deg"
) -> dict[str, tuple[str, str]]:
    """name -> (markdown, csv) for Table 2 (full18), Table 3 (sparse6) and the ratio; a cell
    of several EM seeds prints mean ± std (module docstring)."""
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
    full_v, sparse_v = seed_values(jobs, "full18", metric), seed_values(jobs, "sparse6", metric)
    full, sparse = aggregate(full_v), aggregate(sparse_v)
    out = {}
    if which in ("2", "3"):  # "3-only": Table 3 without its full18 half
        rows = _rows(full, "{:.2f}")
        title = f"Table 2: reconstruction error with full18 markers ({unit}){_seed_note(full)}"
        out["table2"] = (markdown(title, rows), to_csv(rows, full))
    if which in ("3", "3-only"):
        rows = _rows(sparse, "{:.2f}")
        title = f"Table 3: reconstruction error with sparse6 markers ({unit}){_seed_note(sparse)}"
        out["table3"] = (markdown(title, rows), to_csv(rows, sparse))
    if which == "3":
        # per seed (the seeds both markersets ran), then over seeds; NaN stays n/a
        per_seed = {
            k: {s: v / full_v[k][s] for s, v in by_seed.items() if full_v.get(k, {}).get(s)}
            for k, by_seed in sparse_v.items()
        }
        ratio = aggregate({k: v for k, v in per_seed.items() if v})
        rows = _rows(ratio, "{:.2f}")
        title = (
            "Table 3b: e_sparse6 / e_full18 (the paper's eq. 17, garbled in print, as a ratio)"
            + _seed_note(ratio)
        )
        out["table3_ratio"] = (markdown(title, rows), to_csv(rows, ratio))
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
