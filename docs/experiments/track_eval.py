"""Shared machinery of select_defaults.py and robustness.py: reconstruct catalog clips from
sparse6 markers under take- or source-held-out priors and score how well the track holds.

Per clip (first `seconds` at 120 Hz, the subject's own skeleton, exact markers): mean error
(deg per joint angle, 21 joints), the error of every whole 1-second span (is the track lost
anywhere?), the jerk ratio (reconstruction / reference, evaluation.metrics.jerk), frames the
health signal called lost and frames recovered.

Priors: `take` protocol -- the clips' takes are split into `folds` folds; a fold's prior is
fitted on the database minus that fold's takes (every file of a take). `source` protocol --
a clip's prior is fitted on the database minus its source group (evaluation.protocol). The
database is `whole` (every catalog clip) or `self` (the clip's category only); `bycat` means
a per-category choice given as {category: "self" | "whole"}.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch
import yaml

from motionprior.data import canonical
from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.paths import config_dir
from motionprior.evaluation.metrics import sequence_errors
from motionprior.evaluation.prior_cache import fit_or_load
from motionprior.evaluation.protocol import group_ids
from motionprior.features import PoseFeaturizer
from motionprior.recon.markers import load_markerset, synthesize_markers
from motionprior.recon.reconstructor import ReconConfig, Reconstructor, sequences_from_markers

CACHE = Path(os.environ.get("MOTIONPRIOR_CACHE", "runs/cache"))  # paths.cache
FPS = 120
JOINTS = list(range(1, len(canonical.JOINTS)))  # the 21 non-root joints


def recon_defaults() -> dict:
    """conf/recon/gn.yaml (ReconConfig's defaults) as a dict."""
    return yaml.safe_load((config_dir() / "recon" / "gn.yaml").read_text())


def _pool(cat: Catalog, category: str, db: str) -> list:
    return list(cat.clips) if db == "whole" else list(cat.select(category=category))


def assign_priors(
    cat: Catalog, clips: list, protocol: str, db: str | dict, folds: int, prior: str = "fa"
) -> tuple[list, list[int], list[str]]:
    """One prior per (training set): returns (priors, group of each clip, prior names).

    A prior is named by what it was fitted on: `<family>-<db>-minus-<fold or source>`.
    """
    prior_cfg = yaml.safe_load((config_dir() / "prior" / f"{prior}.yaml").read_text())
    data_cfg = {"fps": FPS, "window": 1, "stride": 4, "max_windows": 60000, "seed": 0}
    feat = PoseFeaturizer.full(len(canonical.JOINTS))

    def load(cl):
        return load_canonical(cat, cl, FPS, CACHE / "motions", progress=False)

    if protocol == "take":
        takes = sorted({c.take_id for c in clips})
        fold_of = {t: i % folds for i, t in enumerate(takes)}
        held = {c.key: fold_of[c.take_id] for c in clips}
        out_takes = {f: {t for t, g in fold_of.items() if g == f} for f in range(folds)}
    elif protocol == "source":
        gid = group_ids(cat, "source")
        held = {c.key: gid[c.key] for c in clips}
    else:
        raise ValueError(f"protocol must be take or source, got {protocol!r}")
    priors, names, keys, groups = [], [], {}, []
    for c in clips:
        d = db[c.category] if isinstance(db, dict) else db
        key = (d, c.category if d == "self" else "", held[c.key])
        if key not in keys:
            pool = _pool(cat, c.category, d)
            if protocol == "take":
                train = [x for x in pool if x.take_id not in out_takes[held[c.key]]]
                what = f"fold{held[c.key]}"
            else:
                train = [x for x in pool if gid[x.key] != held[c.key]]
                what = held[c.key].split("__")[0][:20]
            p, _, _ = fit_or_load(
                prior_cfg, train, load, data_cfg, CACHE / "priors", featurizer=feat
            )
            keys[key] = len(priors)
            priors.append(p)
            names.append(f"{prior}-{d}{'-' + c.category if d == 'self' else ''}-minus-{what}")
        groups.append(keys[key])
    return priors, groups, names


def span_errors(per_frame: np.ndarray, span: int = FPS) -> np.ndarray:
    """(S,) mean error of each whole `span`-frame window, stepped by half a span."""
    T = per_frame.shape[0]
    if T < span:
        return np.array([per_frame.mean()])
    starts = range(0, T - span + 1, span // 2)
    return np.array([per_frame[s : s + span].mean() for s in starts])


def reconstruct_clips(
    cat: Catalog,
    clips: list,
    priors: list,
    groups: list[int],
    seconds: float,
    recon: dict | None = None,
) -> list[dict]:
    """Reconstruct the clips (one batch) and score each (see the module docstring)."""
    ms = load_markerset("sparse6")
    feat = PoseFeaturizer.full(len(canonical.JOINTS))
    refs = [
        load_canonical(cat, [c], FPS, CACHE / "motions", progress=False)[0].slice(
            0, int(seconds * FPS)
        )
        for c in clips
    ]
    mk = [synthesize_markers(r, ms) for r in refs]
    seq = sequences_from_markers([r.skeleton for r in refs], [p for p, _ in mk], [o for _, o in mk])
    cfg = dict(recon_defaults(), **(recon or {}))
    rec = Reconstructor(feat, priors, ms, refs[0].skeleton, ReconConfig(**cfg))
    with torch.no_grad():
        res = rec.reconstruct(seq, groups)
    out = []
    for b, (c, r) in enumerate(zip(clips, refs, strict=True)):
        T = r.num_frames
        local = res.local_rotations[b, :T].numpy()
        root = res.root_positions[b, :T].numpy()
        e = sequence_errors(r, local, root)
        per_frame = e.rot_deg[:, JOINTS].mean(1)
        spans = span_errors(per_frame)
        out.append(
            {
                "clip": c.key,
                "category": c.category,
                "err_deg": float(per_frame.mean()),
                "worst_span_deg": float(spans.max()),
                "spans": len(spans),
                "spans_over30": int((spans > 30).sum()),
                "spans_over45": int((spans > 45).sum()),
                "jerk_ratio": float(e.jerk[0] / max(e.jerk[1], 1e-9)),
                "lost_frames": int(res.lost[b, :T].sum()),
                "recovered_frames": int(res.recovered[b, :T].sum()),
                "frames": T,
            }
        )
    return out


def summarize(rows: list[dict]) -> dict:
    """Mean error over categories (each category's clip mean), worst clip, span shares,
    jerk ratio (mean over clips), frames recovered."""
    cats = sorted({r["category"] for r in rows})
    by_cat = {k: float(np.mean([r["err_deg"] for r in rows if r["category"] == k])) for k in cats}
    worst = max(rows, key=lambda r: r["err_deg"])
    spans = sum(r["spans"] for r in rows)
    return {
        "mean_deg": float(np.mean(list(by_cat.values()))),
        **{f"{k}_deg": v for k, v in by_cat.items()},
        "worst_clip": worst["clip"],
        "worst_deg": worst["err_deg"],
        "worst_vs_category_mean": worst["err_deg"] / by_cat[worst["category"]],
        "share_spans_over30": sum(r["spans_over30"] for r in rows) / spans,
        "share_spans_over45": sum(r["spans_over45"] for r in rows) / spans,
        "worst_span_deg": max(r["worst_span_deg"] for r in rows),
        "jerk_ratio": float(np.mean([r["jerk_ratio"] for r in rows])),
        "recovered_frames": sum(r["recovered_frames"] for r in rows),
        "lost_frames": sum(r["lost_frames"] for r in rows),
        "frames": sum(r["frames"] for r in rows),
        "clips": len(rows),
    }
