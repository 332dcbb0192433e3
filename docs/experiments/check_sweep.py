"""Check a finished sweep against the protocol: one joint set, database-independent IK rows,
no take on both sides of any fold.

    python docs/experiments/check_sweep.py runs/paper runs/paper_loo runs/smoke

For every sweep folder: every `metrics.json` lists the same `joints`; the `prior=none` jobs of
the self and whole databases that reconstruct the same test clips have the same error (the
no-prior solve cannot depend on the training pool); every `splits.json` fold's test takes are
disjoint from its training takes. Prints one line per check and exits 1 if any fails.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from motionprior.data.catalog import Catalog
from motionprior.data.paths import default_data_root


def check(sweep: Path, take_of: dict[str, str]) -> list[str]:
    failures = []
    jobs = []
    for path in sorted(sweep.rglob("metrics.json")):
        m = json.loads(path.read_text())
        if "err_deg" in m:
            jobs.append((path.parent, m))
    joint_sets = {tuple(m["joints"]) for _, m in jobs}
    sizes = sorted({len(js) for js in joint_sets})
    print(f"{sweep}: {len(jobs)} jobs, {len(joint_sets)} joint set(s) of {sizes} joints")
    if len(joint_sets) != 1:
        failures.append(f"{sweep}: {len(joint_sets)} different joint sets")
    none = {}
    for _, m in jobs:
        j = m["job"]
        if j["prior"] == "none":
            key = (j["category"], j["markerset"], j.get("group"), j.get("skeleton"))
            none.setdefault(key, {})[j["db"]] = m
    pairs = 0
    for key, by_db in sorted(none.items()):
        if {"self", "whole"} <= set(by_db):
            a, b = by_db["self"], by_db["whole"]
            if a["per_clip_deg"].keys() != b["per_clip_deg"].keys():
                continue  # different test clips (e.g. a source fold only one database has)
            pairs += 1
            if abs(a["err_deg"] - b["err_deg"]) > 1e-6 * abs(a["err_deg"]):
                failures.append(f"{sweep}: none {key}: self {a['err_deg']} != whole {b['err_deg']}")
    print(f"  prior=none self vs whole: {pairs} pair(s) with the same test clips compared")
    folds = 0
    for path in sorted(sweep.rglob("splits.json")):
        for fold in json.loads(path.read_text())["folds"]:
            folds += 1
            leak = {take_of[k] for k in fold["test"]} & {take_of[k] for k in fold["train"]}
            if leak:
                failures.append(f"{path}: fold {fold['fold']} leaks takes {sorted(leak)}")
    print(f"  splits: {folds} folds checked for shared takes")
    return failures


def main(argv: list[str]) -> int:
    take_of = {c.key: c.take_id for c in Catalog.read(default_data_root()).clips}
    failures = [f for d in argv for f in check(Path(d), take_of)]
    for f in failures:
        print("FAIL", f)
    print("all checks pass" if not failures else f"{len(failures)} check(s) failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
