"""Does the track hold? Catalog clips reconstructed with take-held-out priors.

Clips: the test clips of Table 3 (evaluation.protocol.test_clips, 12 per paper category, seed
0), the first `--per-category` of each (all with --per-category 12), first `--seconds` s at
120 Hz, sparse6 markers (exact), the subject's own skeleton. Takes held out in `--folds` folds
(a fold's prior is fitted on its database minus the fold's takes). Per configuration: mean
error, worst clip and its ratio to its category's mean, share of 1-second spans over 30 and
over 45 deg, frames recovered, jerk ratio.

    python docs/experiments/robustness.py --per-category 3 --folds 2 \
        --config paper --config old=whole --config new=whole:recover:smooth=10000

A config is NAME=DB[:recover][:smooth=W] (DB self | whole | bycat:walking=self,...); `paper`
alone means self without recovery or smoothing (the paper's configuration, fa, gn).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from track_eval import assign_priors, reconstruct_clips, summarize  # noqa: E402

from motionprior.data.catalog import Catalog  # noqa: E402
from motionprior.data.paths import default_data_root  # noqa: E402
from motionprior.evaluation.protocol import PAPER_CATEGORIES, test_clips  # noqa: E402


def parse(spec: str) -> tuple[str, object, dict]:
    if spec == "paper":
        return "paper", "self", {"recover": False, "smooth_weight": 0.0}
    name, rest = spec.split("=", 1)
    parts = rest.split(":")
    db: object = parts[0]
    if db.startswith("bycat"):
        db = dict(kv.split("=") for kv in parts[1].split(","))
        parts = parts[1:]
    recon = {"recover": "recover" in parts[1:], "smooth_weight": 0.0}
    for p in parts[1:]:
        if p.startswith("smooth="):
            recon["smooth_weight"] = float(p.split("=")[1])
    return name, db, recon


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--per-category", type=int, default=3)
    ap.add_argument("--folds", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--config", action="append", default=[])
    ap.add_argument("--json", default="runs/robustness.jsonl")
    ap.add_argument("--table", action="store_true", help="print the markdown table of --json")
    a = ap.parse_args()
    if a.table:
        return table(a.json)
    torch.set_num_threads(1)
    cat = Catalog.read(default_data_root())
    clips = [c for k in PAPER_CATEGORIES for c in test_clips(cat, k, 12, 0)[: a.per_category]]
    print("clips:", [c.key for c in clips], flush=True)
    for spec in a.config or ["paper"]:
        name, db, recon = parse(spec)
        t0 = time.perf_counter()
        priors, groups, names = assign_priors(cat, clips, "take", db, a.folds)
        rows = reconstruct_clips(cat, clips, priors, groups, a.seconds, recon)
        s = summarize(rows)
        line = {"config": name, "spec": spec, "priors": sorted(set(names)), **s}
        line["seconds"] = round(time.perf_counter() - t0)
        print(json.dumps(line), flush=True)
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        with open(a.json, "a") as f:
            f.write(json.dumps({**line, "rows": rows}) + "\n")


def table(path: str) -> None:
    """Markdown rows, one per configuration (the latest run of each name)."""
    rows = {}
    for text in Path(path).read_text().splitlines():
        d = json.loads(text)
        rows[d["config"]] = d
    print(
        "| config | clips | mean deg | worst clip (deg, x its category mean) | spans > 30 | "
        "spans > 45 | worst span | jerk ratio | frames lost / recovered |"
    )
    print("|---|---:|---:|---|---:|---:|---:|---:|---:|")
    for d in rows.values():
        print(
            f"| {d['config']} (`{d['spec']}`) | {d['clips']} | {d['mean_deg']:.2f} | "
            f"{d['worst_clip'].split('/')[-1]} ({d['worst_deg']:.1f}, "
            f"{d['worst_vs_category_mean']:.2f}x) | {100 * d['share_spans_over30']:.1f}% | "
            f"{100 * d['share_spans_over45']:.1f}% | {d['worst_span_deg']:.1f} | "
            f"{d['jerk_ratio']:.2f} | {d['lost_frames']} / {d['recovered_frames']} |"
        )


if __name__ == "__main__":
    main()
