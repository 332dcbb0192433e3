"""Adding downloaded CMU trials to a catalog, so the commands can use them at once.

`add_cmu_trials(catalog_csv, folder)` appends a row for every `<subject>/<subject>_<trial>.amc`
under `folder` (its skeleton `<subject>/<subject>.asf` beside it) that the catalog does not
list yet: category from the trial lists of cmu_trials.yaml (else "other"), frames counted in
the file, 120 fps (CMU's rate), rig `cmu-asf`, take `cmu:<trial>` (as the shipped catalog
names CMU takes, so a trial stored twice is one take). Paths are relative to the catalog.
"""

from __future__ import annotations

import csv
import hashlib
import os
from pathlib import Path

from motionprior.data.cmu import trial_lists

COLUMNS = [
    "path", "source", "category", "description", "frames", "fps", "skeleton", "license",
    "asf", "original_path", "sha256", "take",
]  # fmt: skip
LICENSE = "CMU Graphics Lab mocap terms: free for research and commercial use; acknowledgement"


def _categories() -> dict[str, str]:
    """trial id -> category, from the named trial lists."""
    out: dict[str, str] = {}
    for lists in trial_lists().values():
        for category, ids in lists.items():
            for t in ids:
                out.setdefault(t, category if category != "all" else "other")
    return out


def _frames(amc: Path) -> int:
    """The frame count of an AMC file: its lines holding only a frame number."""
    with open(amc, errors="replace") as f:
        return sum(1 for line in f if line.strip().isdigit())


def add_cmu_trials(catalog_csv: str | os.PathLike, folder: str | os.PathLike) -> list[str]:
    """Append the AMC trials under `folder` missing from `catalog_csv` (created if absent);
    returns the paths added."""
    csv_path = Path(catalog_csv)
    root = csv_path.parent.resolve()
    rows, header = [], COLUMNS
    if csv_path.is_file():
        with open(csv_path, newline="") as f:
            reader = csv.DictReader(f)
            header = list(reader.fieldnames or COLUMNS)
            rows = list(reader)
    known = {r["path"] for r in rows}
    cats = _categories()
    added = []
    for amc in sorted(Path(folder).resolve().glob("*/*.amc")):
        rel = os.path.relpath(amc, root).replace(os.sep, "/")
        asf = amc.parent / f"{amc.parent.name}.asf"
        if rel in known or not asf.is_file():
            continue
        trial = amc.stem
        rows.append(
            {
                "path": rel,
                "source": "cmu-download",
                "category": cats.get(trial, "other"),
                "description": f"CMU {trial} (motionprior-data download)",
                "frames": str(_frames(amc)),
                "fps": "120",
                "skeleton": "cmu-asf",
                "license": LICENSE,
                "asf": os.path.relpath(asf, root).replace(os.sep, "/"),
                "original_path": f"{amc.parent.name}/{amc.name}",
                "sha256": hashlib.sha256(amc.read_bytes()).hexdigest(),
                "take": f"cmu:{trial}",
            }
        )
        added.append(rel)
    if added:
        csv_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = csv_path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=header, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
        os.replace(tmp, csv_path)
    return added
