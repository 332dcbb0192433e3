"""Choose the recommended configuration on validation takes of *unseen sources*: never on a
clip any table reconstructs.

Validation clips: takes of walking, golf and `other` that are not test clips of any table
(eval.max_test_clips 12, seed 0; jumping and punching have no other takes), up to N per
category spread over rigs, first 2.5 s at 120 Hz. Each is reconstructed from sparse6 markers
(recon=gn) under a prior fitted on the whole catalog minus the clip's *source group* (the
source-held-out protocol of motionprior/evaluation/protocol.py: its capture setup is unseen).
One JSON line per setting: mean error per category and per clip.

    python docs/experiments/unseen_validate.py OUT.json paper k20 mirror ...
    python docs/experiments/unseen_validate.py --list        (the settings known by name)
    python docs/experiments/unseen_validate.py --summary OUT.json [OUT2.json ...]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from motionprior.data import canonical
from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.paths import config_dir, default_data_root
from motionprior.evaluation.metrics import sequence_errors
from motionprior.evaluation.prior_cache import fit_or_load
from motionprior.evaluation.protocol import PAPER_CATEGORIES, group_ids, test_clips
from motionprior.features import PoseFeaturizer
from motionprior.recon.markers import load_markerset, synthesize_markers
from motionprior.recon.reconstructor import ReconConfig, Reconstructor, sequences_from_markers

CATEGORIES = ("walking", "golf", "other")
CACHE = Path(os.environ.get("MOTIONPRIOR_CACHE", "runs/cache"))  # paths.cache

# name -> overrides of (prior, data, recon); "paper" is K=50 d=5 fa, stride 4, window 1
SETTINGS: dict[str, dict] = {
    "paper": {},
    "k10": {"prior": {"n_components": 10}},
    "k20": {"prior": {"n_components": 20}},
    "k100": {"prior": {"n_components": 100}},
    "d10": {"prior": {"latent_dim": 10}},
    "d20": {"prior": {"latent_dim": 20}},
    "floor0.1": {"prior": {"reg_covar": 0.1}},
    "floor0.01": {"prior": {"reg_covar": 0.01}},
    "floor0.3": {"prior": {"reg_covar": 0.3}},
    "mirror": {"data": {"mirror": True}},
    "focus1": {"data": {"focus_stride": 1}},
    "w0.5": {"recon": {"prior_weight": 0.5}},
    "w0.25": {"recon": {"prior_weight": 0.25}},
    "w2": {"recon": {"prior_weight": 2.0}},
    "sig5mm": {"recon": {"sigma_p": 0.005, "sigma_r": 0.02}},
    "m2": {"recon": {"window": 2}},
}


def combine(names: list[str]) -> dict:
    out: dict = {"prior": {}, "data": {}, "recon": {}}
    for n in names:
        for part, kv in SETTINGS[n].items():
            out[part].update(kv)
    return out


def validation_clips(cat: Catalog, per_category: int) -> list:
    tested = {c.take_id for k in PAPER_CATEGORIES for c in test_clips(cat, k, 12, 0)}
    picked = []
    for k in CATEGORIES:
        rest = Catalog(cat.root, [c for c in cat.select(category=k) if c.take_id not in tested])
        picked += test_clips(rest, k, per_category, 1)
    return picked


def run_setting(cat: Catalog, val: list, name: str, seconds: float) -> dict:
    over = combine(name.split("+"))
    gid = group_ids(cat, "source")

    def load(clips):
        return load_canonical(cat, clips, 120, CACHE / "motions", progress=False)

    prior_cfg = yaml.safe_load((config_dir() / "prior" / "fa.yaml").read_text())
    prior_cfg.update(over["prior"])
    solver = yaml.safe_load((config_dir() / "recon" / "gn.yaml").read_text())
    solver.update(over["recon"])
    data_cfg = {"fps": 120, "window": solver["window"], "stride": 4, "max_windows": 60000}
    data_cfg["seed"] = 0
    extra = dict(over["data"])
    feat = PoseFeaturizer.full(len(canonical.JOINTS))
    ms = load_markerset("sparse6")
    priors, keys, groups, refs = [], {}, [], []
    t0 = time.perf_counter()
    for clip in val:
        d = dict(data_cfg, **{k: v for k, v in extra.items() if k != "focus_stride"})
        if "focus_stride" in extra:
            d.update(focus=clip.category, focus_stride=extra["focus_stride"])
        fit_key = (gid[clip.key], json.dumps(d, sort_keys=True))
        if fit_key not in keys:
            train = [c for c in cat.clips if gid[c.key] != gid[clip.key]]
            prior, _, _ = fit_or_load(prior_cfg, train, load, d, CACHE / "priors", featurizer=feat)
            keys[fit_key] = len(priors)
            priors.append(prior)
        groups.append(keys[fit_key])
        refs.append(load([clip])[0].slice(0, int(seconds * 120)))
    fit_s = time.perf_counter() - t0
    mk = [synthesize_markers(r, ms) for r in refs]
    seq = sequences_from_markers([r.skeleton for r in refs], [p for p, _ in mk], [o for _, o in mk])
    rec = Reconstructor(feat, priors, ms, refs[0].skeleton, ReconConfig(**solver))
    t1 = time.perf_counter()
    res = rec.reconstruct(seq, groups)
    joints = list(range(1, len(canonical.JOINTS)))
    per_clip = {}
    for b, r in enumerate(refs):
        e = sequence_errors(
            r,
            res.local_rotations[b, : r.num_frames].numpy(),
            res.root_positions[b, : r.num_frames].numpy(),
        )
        per_clip[val[b].key] = round(float(e.rot_deg[:, joints].mean()), 2)
    by_cat = {
        k: float(np.mean([per_clip[c.key] for c in val if c.category == k])) for k in CATEGORIES
    }
    return {
        "setting": name,
        "mean": float(np.mean(list(by_cat.values()))),
        **{k: round(v, 2) for k, v in by_cat.items()},
        "fits": len(priors),
        "fit_seconds": round(fit_s, 1),
        "recon_seconds": round(time.perf_counter() - t1, 1),
        "per_clip": per_clip,
    }


def summary(paths: list[str]) -> None:
    rows = {}
    for p in paths:
        for line in Path(p).read_text().splitlines():
            r = json.loads(line)
            rows[r["setting"]] = r
    base = rows.get("paper", {}).get("mean")
    print("| setting | walking | golf | other | mean | vs paper |")
    print("|---|---:|---:|---:|---:|---:|")
    for r in sorted(rows.values(), key=lambda r: r["mean"]):
        rel = f"{100 * (r['mean'] / base - 1):+.0f}%" if base else ""
        print(
            f"| {r['setting']} | {r['walking']:.2f} | {r['golf']:.2f} | {r['other']:.2f} "
            f"| {r['mean']:.2f} | {rel} |"
        )


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", nargs="?")
    ap.add_argument("settings", nargs="*", help="names, '+' combines: k20+mirror")
    ap.add_argument("--per-category", type=int, default=6)
    ap.add_argument("--seconds", type=float, default=2.5)
    ap.add_argument("--list", action="store_true")
    ap.add_argument("--summary", nargs="+", metavar="JSON")
    a = ap.parse_args()
    if a.list:
        print(json.dumps(SETTINGS, indent=1))
    elif a.summary:
        summary(a.summary)
    else:
        torch.set_num_threads(1)
        cat = Catalog.read(default_data_root())
        val = validation_clips(cat, a.per_category)
        print(json.dumps({"validation": [c.key for c in val]}), flush=True)
        for name in a.settings:
            row = run_setting(cat, val, name, a.seconds)
            print(json.dumps(row), flush=True)
            with open(a.out, "a") as f:
                f.write(json.dumps(row) + "\n")
