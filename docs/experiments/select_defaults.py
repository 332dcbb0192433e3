"""Choose motionprior-reconstruct's defaults by a procedure, on validation takes only.

Validation clips: takes of walking, golf and `other` that are no test clip of any table
(eval.max_test_clips 12, seed 0, as docs/experiments/unseen_validate.py; jumping and punching
have no takes besides their test clips), `--per-category` per category from the CMU source
group (walking, other) and the golf2 source (golf) so that the source-held-out protocol needs
few fits; first `--seconds` s at 120 Hz, sparse6 markers, the subject's skeleton.

Both protocols of motionprior/evaluation/protocol.py:
- takes held out: one prior per database fitted on it minus every validation take;
- sources held out: one prior per database and source group, minus that group.

Candidates: database (self, whole, and by category -- each category's better of the two on
the take protocol), smoothing weight (recon.smooth_weight), recovery on/off; prior family
`--families` (fa by default; ppca, ... cost one more set of fits each). The paper's
configuration is fa, self database, gn, no smoothing, no recovery. The chosen default is the
candidate of lowest mean take-held-out error among those no worse than the paper's there and
better than it on source-held-out; jerk ratio breaks near-ties (within 1%).

    python docs/experiments/select_defaults.py            (the default run, ~20 min one core)
    python docs/experiments/select_defaults.py --out docs/select_defaults.md --per-category 3

Writes a markdown table (--out, default docs/select_defaults.md) and one JSON line per run to
--json (default runs/select_defaults.jsonl).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from track_eval import assign_priors, reconstruct_clips, summarize  # noqa: E402

from motionprior.data.catalog import Catalog  # noqa: E402
from motionprior.data.paths import default_data_root  # noqa: E402
from motionprior.evaluation.protocol import (  # noqa: E402
    PAPER_CATEGORIES,
    group_ids,
    test_clips,
)

CATEGORIES = ("walking", "golf", "other")
SOURCES = {"walking": "cyun9601", "other": "cyun9601", "golf": "chudai8141"}


def validation_clips(cat: Catalog, per_category: int) -> list:
    tested = {c.take_id for k in PAPER_CATEGORIES for c in test_clips(cat, k, 12, 0)}
    gid = group_ids(cat, "source")
    picked = []
    for k in CATEGORIES:
        pool = [
            c
            for c in cat.select(category=k)
            if c.take_id not in tested and SOURCES[k] in gid[c.key] and c.frames >= 240
        ]
        pool.sort(key=lambda c: c.key)
        step = max(1, len(pool) // per_category)
        picked += pool[::step][:per_category]
    return picked


def candidates(smooth: list[float]) -> list[dict]:
    """recon overrides per candidate (the database is crossed with these)."""
    out = [{"name": "paper-solver", "recon": {"recover": False, "smooth_weight": 0.0}}]
    out.append({"name": "recover", "recon": {"recover": True, "smooth_weight": 0.0}})
    for w in smooth:
        if w > 0:
            out.append({"name": f"recover+smooth{w:g}", "recon": {"smooth_weight": w}})
    return out


def by_category(rows_self: list[dict], rows_whole: list[dict], pick: dict) -> list[dict]:
    return [
        s if pick[s["category"]] == "self" else w
        for s, w in zip(rows_self, rows_whole, strict=True)
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--per-category", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--smooth", default="1000", help="smoothing weights to try")
    ap.add_argument("--families", default="fa")
    ap.add_argument("--out", default="docs/select_defaults.md")
    ap.add_argument("--json", default="runs/select_defaults.jsonl")
    ap.add_argument("--protocols", default="take,source", help="run these (parallel runs)")
    ap.add_argument("--table-only", action="store_true", help="tables from --json alone")
    a = ap.parse_args()
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    cat = Catalog.read(default_data_root())
    val = validation_clips(cat, a.per_category)
    print("validation:", [c.key for c in val], flush=True)
    smooth = [float(x) for x in a.smooth.split(",") if x]
    cands = candidates(smooth)
    results: dict = {}  # (protocol, family, db, candidate) -> per-clip rows
    prior_names: dict = {}
    for protocol in [] if a.table_only else a.protocols.split(","):
        for fam in a.families.split(","):
            for db in ("self", "whole"):
                priors, groups, names = assign_priors(cat, val, protocol, db, 1, fam)
                prior_names[(protocol, fam, db)] = sorted(set(names))
                for c in cands:
                    if fam != "fa" and c["name"] == "paper-solver":
                        continue
                    rows = reconstruct_clips(cat, val, priors, groups, a.seconds, c["recon"])
                    results[(protocol, fam, db, c["name"])] = rows
                    s = summarize(rows)
                    line = {"protocol": protocol, "family": fam, "db": db, "candidate": c["name"]}
                    print(json.dumps({**line, **s}), flush=True)
                    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
                    with open(a.json, "a") as f:
                        names = prior_names[(protocol, fam, db)]
                        f.write(json.dumps({**line, **s, "priors": names, "rows": rows}) + "\n")
    if a.protocols != "take,source" and not a.table_only:
        return  # a partial run: `--table-only` once every protocol has run
    # every run recorded in --json (the latest of each), for the validation clips of this run
    keys = {c.key for c in val}
    for text in Path(a.json).read_text().splitlines():
        d = json.loads(text)
        if {r["clip"] for r in d["rows"]} != keys or d["candidate"] not in {
            c["name"] for c in cands
        }:
            continue
        results[(d["protocol"], d["family"], d["db"], d["candidate"])] = d["rows"]
        prior_names[(d["protocol"], d["family"], d["db"])] = d.get("priors", [])
    # by category: each category's better database, chosen on the take protocol (per family
    # and candidate), applied to both protocols
    table = []
    for (protocol, fam, db, cname), rows in list(results.items()):
        table.append((protocol, fam, db, cname, summarize(rows)))
    for fam in a.families.split(","):
        for c in cands:
            key_s, key_w = ("take", fam, "self", c["name"]), ("take", fam, "whole", c["name"])
            if key_s not in results:
                continue
            ss, sw = summarize(results[key_s]), summarize(results[key_w])
            pick = {
                k: ("self" if ss[f"{k}_deg"] <= sw[f"{k}_deg"] else "whole") for k in CATEGORIES
            }
            label = "bycat(" + ",".join(f"{k}={pick[k]}" for k in CATEGORIES) + ")"
            for protocol in ("take", "source"):
                rows = by_category(
                    results[(protocol, fam, "self", c["name"])],
                    results[(protocol, fam, "whole", c["name"])],
                    pick,
                )
                table.append((protocol, fam, label, c["name"], summarize(rows)))
    paper = {p: s for p, f, d, c, s in table if f == "fa" and d == "self" and c == "paper-solver"}
    configs = sorted({(f, d, c) for _, f, d, c, _ in table})
    score = {}
    for f, d, c in configs:
        tk = next(s for p, f2, d2, c2, s in table if (p, f2, d2, c2) == ("take", f, d, c))
        sr = next(s for p, f2, d2, c2, s in table if (p, f2, d2, c2) == ("source", f, d, c))
        ok = (
            tk["mean_deg"] <= paper["take"]["mean_deg"] + 1e-9
            and sr["mean_deg"] < paper["source"]["mean_deg"]
        )
        score[(f, d, c)] = (tk, sr, ok)
    eligible = [k for k, (tk, sr, ok) in score.items() if ok]
    chosen = None
    if eligible:
        best = min(score[k][0]["mean_deg"] for k in eligible)
        near = [k for k in eligible if score[k][0]["mean_deg"] <= 1.01 * best]
        chosen = min(near, key=lambda k: score[k][0]["jerk_ratio"])
    write_table(a, val, score, chosen, prior_names, time.perf_counter() - t0)


def write_table(a, val, score, chosen, prior_names, seconds) -> None:
    now = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# Defaults chosen on validation takes (docs/experiments/select_defaults.py)",
        "",
        f"{now}, branch track; `python docs/experiments/select_defaults.py "
        f"--per-category {a.per_category} --seconds {a.seconds:g} --smooth {a.smooth} "
        f"--families {a.families}` ({seconds / 60:.0f} min).",
        "",
        f"Validation clips ({len(val)}, first {a.seconds:g} s, sparse6, exact markers, own "
        "skeleton; no test clip of any table): " + ", ".join(f"`{c.key}`" for c in val) + ".",
        "",
        "Priors, named by what they were fitted on: "
        + "; ".join(f"{p}/{f}/{d}: " + ", ".join(n) for (p, f, d), n in prior_names.items())
        + ".",
        "",
        "Error: deg per joint angle (21 joints), mean of the categories' clip means. Spans: "
        "1-second windows (half-overlapping). Jerk: reconstruction / reference, mean over "
        "clips. `paper-solver`: no smoothing, no recovery (the paper's configuration with "
        "the fa self database).",
        "",
        "| family | database | candidate | take: mean | take: worst clip | take: spans>30 | "
        "take: jerk | take: recovered | source: mean | source: worst | source: jerk | "
        "eligible |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for (f, d, c), (tk, sr, ok) in sorted(score.items(), key=lambda kv: kv[1][0]["mean_deg"]):
        mark = " **chosen**" if (f, d, c) == chosen else ""
        lines.append(
            f"| {f} | {d} | {c}{mark} | {tk['mean_deg']:.2f} | {tk['worst_deg']:.1f} | "
            f"{100 * tk['share_spans_over30']:.0f}% | {tk['jerk_ratio']:.2f} | "
            f"{tk['recovered_frames']} | {sr['mean_deg']:.2f} | {sr['worst_deg']:.1f} | "
            f"{sr['jerk_ratio']:.2f} | {'yes' if ok else 'no'} |"
        )
    lines.append("")
    if chosen:
        lines.append(f"Chosen: family {chosen[0]}, database {chosen[1]}, {chosen[2]}.")
    else:
        lines.append("No candidate is no worse than the paper's on takes and better on sources.")
    per_cat = ["", "Per category (take protocol, mean deg):", ""]
    cats = [k for k in CATEGORIES]
    per_cat.append("| family | database | candidate | " + " | ".join(cats) + " |")
    per_cat.append("|---|---|---|" + "---:|" * len(cats))
    for (f, d, c), (tk, _, _) in sorted(score.items()):
        per_cat.append(
            f"| {f} | {d} | {c} | " + " | ".join(f"{tk[k + '_deg']:.2f}" for k in cats) + " |"
        )
    Path(a.out).write_text("\n".join(lines + per_cat) + "\n")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
