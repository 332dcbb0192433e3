"""Choose the covariance floor (reg_covar) and the marker sigmas (sigma_p, sigma_r) on
validation takes: never on a clip any table reconstructs.

For one category (walking or golf: jumping and punching have no take outside the paper
sweep's test clips), the takes that are not test clips of the paper sweep (eval.max_test_clips
12, seed 0) are split into validation takes (up to 6, spread over rigs, first 2.5 s at 120 Hz)
and training takes (the rest). Each of the paper's four priors (K=50, d=5) is fitted on the
training takes with each floor, and reconstructs the validation takes from sparse6 and full18
markers with each sigma setting (recon=gn, as the tables). Prints one JSON line per setting
and writes them all to OUT (a JSON file), with the validation and training clip keys.

    python docs/experiments/tune_floor_and_sigma.py walking runs/tune-walking.json
    python docs/experiments/tune_floor_and_sigma.py golf runs/tune-golf.json
    python docs/experiments/tune_floor_and_sigma.py walking runs/tune-w2.json --floors 0.03 0.1
    python docs/experiments/tune_floor_and_sigma.py --summary runs/tune-*.json
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict

import numpy as np
import torch
import yaml

from motionprior.data import canonical
from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.paths import config_dir, default_data_root
from motionprior.evaluation.metrics import sequence_errors
from motionprior.evaluation.prior_cache import fit_or_load
from motionprior.evaluation.protocol import test_clips
from motionprior.features import PoseFeaturizer
from motionprior.recon.markers import load_markerset, synthesize_markers
from motionprior.recon.reconstructor import ReconConfig, Reconstructor, sequences_from_markers

PRIORS = ("fa", "ppca", "ksubspaces", "isotropic")
FLOORS = (1e-4, 1e-3, 1e-2)
SIGMAS = ((0.01, 0.05), (0.005, 0.02), (0.002, 0.005), (0.001, 0.002))


def validation_split(cat: Catalog, category: str) -> tuple[list, list]:
    """(validation clips, training clips) among the takes no table tests."""
    tested = {c.take_id for c in test_clips(cat, category, 12, 0)}
    rest = Catalog(cat.root, [c for c in cat.select(category=category) if c.take_id not in tested])
    val = test_clips(rest, category, 6, 1)
    val_takes = {c.take_id for c in val}
    return val, [c for c in rest.clips if c.take_id not in val_takes]


def run(category: str, out: str, floors: tuple[float, ...] = FLOORS) -> None:
    torch.set_num_threads(1)
    cat = Catalog.read(default_data_root())
    val, train = validation_split(cat, category)

    def load(clips):
        return load_canonical(cat, clips, 120, "runs/cache/motions", progress=False)

    refs = [m.slice(0, 300) for m in load(val)]
    data = yaml.safe_load((config_dir() / "data" / f"{category}.yaml").read_text())
    solver = yaml.safe_load((config_dir() / "recon" / "gn.yaml").read_text())
    data_cfg = {
        "fps": 120,
        "window": solver["window"],
        "stride": data["train_stride"],
        "max_windows": data["max_windows"],
        "seed": 0,
    }
    feat = PoseFeaturizer.full(len(canonical.JOINTS))  # the evaluation's layout
    joints = list(range(1, len(canonical.JOINTS)))
    markers = {n: load_markerset(n) for n in ("sparse6", "full18")}
    mk = {n: [synthesize_markers(r, ms) for r in refs] for n, ms in markers.items()}
    rows = []
    for name in (*PRIORS, "none"):
        for floor in floors if name != "none" else (None,):
            prior = None
            if name != "none":
                pc = yaml.safe_load((config_dir() / "prior" / f"{name}.yaml").read_text())
                pc["reg_covar"] = floor
                prior, _, _ = fit_or_load(
                    pc, train, load, data_cfg, "runs/cache/priors", featurizer=feat
                )
            for ms_name, ms in markers.items():
                seq = sequences_from_markers(
                    [r.skeleton for r in refs],
                    [p for p, _ in mk[ms_name]],
                    [o for _, o in mk[ms_name]],
                )
                for sp, sr in SIGMAS:
                    cfg = ReconConfig(**{**solver, "sigma_p": sp, "sigma_r": sr})
                    rec = Reconstructor(feat, prior, ms, refs[0].skeleton, cfg)
                    t0 = time.perf_counter()
                    res = rec.reconstruct(seq)
                    errs = [
                        sequence_errors(
                            r,
                            res.local_rotations[b, : r.num_frames].numpy(),
                            res.root_positions[b, : r.num_frames].numpy(),
                        )
                        for b, r in enumerate(refs)
                    ]
                    deg = [float(e.rot_deg[:, joints].mean()) for e in errs]
                    row = {
                        "category": category,
                        "prior": name,
                        "reg_covar": floor,
                        "markerset": ms_name,
                        "sigma_p": sp,
                        "sigma_r": sr,
                        "err_deg": float(np.mean(deg)),
                        "per_clip_deg": [round(d, 2) for d in deg],
                        "mpjpe_cm": float(np.mean([e.pos_cm.mean() for e in errs])),
                        "seconds": round(time.perf_counter() - t0, 1),
                    }
                    rows.append(row)
                    print(json.dumps(row), flush=True)
    with open(out, "w") as f:
        json.dump(
            {"validation": [c.key for c in val], "train": [c.key for c in train], "rows": rows},
            f,
            indent=1,
        )


def summary(paths: list[str]) -> None:
    """Per prior and markerset, the validation error of each (floor, sigma) setting averaged
    over the categories, best first; and the setting best for all priors together."""
    rows = [r for p in paths for r in json.load(open(p))["rows"]]
    cats = sorted({r["category"] for r in rows})
    setting = ("prior", "markerset", "reg_covar", "sigma_p", "sigma_r")
    unique = {(r["category"], *(r[k] for k in setting)): r["err_deg"] for r in rows}
    mean: dict[tuple, list[float]] = defaultdict(list)
    for key, err in unique.items():  # runs of one category may repeat the no-prior rows
        mean[key[1:]].append(err)
    table = {k: float(np.mean(v)) for k, v in mean.items() if len(v) == len(cats)}
    print(f"validation takes of {', '.join(cats)}; degrees over 21 joints, mean of categories")
    print("| prior | markerset | reg_covar | sigma_p | sigma_r | err_deg |")
    print("|---|---|---:|---:|---:|---:|")
    for (p, ms), group in sorted(
        {(k[0], k[1]): [kk for kk in table if kk[:2] == k[:2]] for k in table}.items()
    ):
        for k in sorted(group, key=table.get)[:3]:
            print(f"| {p} | {ms} | {k[2]} | {k[3]} | {k[4]} | {table[k]:.2f} |")
    for ms in ("sparse6", "full18"):
        joint: dict[tuple, list[float]] = defaultdict(list)
        for k, v in table.items():
            if k[1] == ms and k[0] != "none":
                joint[k[2:]].append(v)
        best = min(
            (s for s in joint if len(joint[s]) == len(PRIORS)), key=lambda s: np.mean(joint[s])
        )
        print(f"{ms}: best for the four priors together: reg_covar, sigma_p, sigma_r = {best}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("category", nargs="?", choices=["walking", "golf"])
    ap.add_argument("out", nargs="?")
    ap.add_argument("--summary", nargs="+", metavar="JSON")
    ap.add_argument("--floors", type=float, nargs="+", default=list(FLOORS))
    a = ap.parse_args()
    if a.summary:
        summary(a.summary)
    else:
        if not (a.category and a.out):
            ap.error("give CATEGORY OUT, or --summary FILES")
        run(a.category, a.out, tuple(a.floors))
