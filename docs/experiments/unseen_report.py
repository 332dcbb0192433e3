"""The "Unseen takes" table of docs/results.md from source-held-out sweeps: per configuration,
markerset and category, the error (degrees, 21 joints) with the per-clip spread (sd, min-max),
and the mean of the four categories; the recommended configuration's change against a
baseline row.

    python docs/experiments/unseen_report.py LABEL=RUNS_DIR[:DB] ... [--baseline LABEL]

RUNS_DIR holds one job folder per (category, markerset) with its metrics.json (a
motionprior-eval sweep); DB picks the jobs of one database (default: whole) and prior fa.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

CATEGORIES = ("walking", "jumping", "punching", "golf")


def jobs(folder: Path, db: str) -> dict[tuple[str, str], dict]:
    out = {}
    for m in folder.glob("*/metrics.json"):
        s = json.loads(m.read_text())
        job = s.get("job", {})
        if job.get("db") != db or job.get("prior") != "fa" or "skipped" in s:
            continue
        out[(job["markerset"], job["category"])] = s
    return out


def main(specs: list[str], baseline: str | None) -> None:
    rows: dict[str, dict] = {}
    for spec in specs:
        label, _, where = spec.partition("=")
        folder, _, db = where.partition(":")
        rows[label] = jobs(Path(folder), db or "whole")
    for ms in ("sparse6", "full18"):
        print(f"\n**{ms}** (degrees; per category: mean, per-clip sd, min-max)\n")
        print("| configuration | " + " | ".join(CATEGORIES) + " | mean |")
        print("|---|" + "---:|" * (len(CATEGORIES) + 1))
        means = {}
        for label, js in rows.items():
            cells, vals = [], []
            for c in CATEGORIES:
                s = js.get((ms, c))
                if s is None:
                    cells.append("n/a")
                    continue
                clip = np.array(list(s["per_clip_deg"].values()))
                vals.append(s["err_deg"])
                cells.append(
                    f"{s['err_deg']:.2f} (sd {clip.std():.1f}, {clip.min():.1f}-{clip.max():.1f})"
                )
            if len(vals) == len(CATEGORIES):
                means[label] = float(np.mean(vals))
            mean = f"{means[label]:.2f}" if label in means else "n/a"
            print(f"| {label} | " + " | ".join(cells) + f" | {mean} |")
        if baseline in means:
            for label, v in means.items():
                if label != baseline:
                    print(
                        f"\n{label} vs {baseline}: {100 * (v / means[baseline] - 1):+.1f}% ({ms})"
                    )
                    for c in CATEGORIES:
                        a, b = rows[label].get((ms, c)), rows[baseline].get((ms, c))
                        if a and b:
                            print(f"  {c}: {100 * (a['err_deg'] / b['err_deg'] - 1):+.1f}%")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("specs", nargs="+", metavar="LABEL=RUNS_DIR[:DB]")
    ap.add_argument("--baseline")
    a = ap.parse_args()
    main(a.specs, a.baseline)
