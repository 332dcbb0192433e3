"""Fitted priors cached on disk, keyed by the prior config, the training clips and the data.

A fold's prior depends on: the prior's config (family, K, d, reg_covar, tol, max_iter, seed),
the exact training clips in their order (keys and content hashes: the window cap's draw and
k-means++ see them in order), the rig file (conf/rig/*.yaml) each was retargeted with, the pose
layout (the featurizer's joints and the rotations of those it holds fixed), how windows are
made (fps, window m, stride, cap) and the source code that fits it and builds its motions
(priors/, features.py, ops/, the readers and retargeting). The key is a hash of all of it; the prior
file and its featurizer/metadata JSON are written to temporary names and renamed, so an
interrupted fit never leaves a file that looks finished. Concurrent jobs (a sweep on several
processes or machines) asking for one key fit it once: the fit holds `<key>.lock` (filelock),
and a job that finds it held waits, then loads what the first wrote.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch
from filelock import FileLock

import motionprior
from motionprior import __version__
from motionprior.data.cache import motion_sources, rig_hash
from motionprior.data.catalog import Clip
from motionprior.data.files import atomic_path, atomic_write, code_hash
from motionprior.data.motion import Motion
from motionprior.features import PoseFeaturizer, mirror_poses, windows
from motionprior.priors import build_prior, load_prior


def training_windows(
    motions: Sequence[Motion],
    featurizer: PoseFeaturizer,
    window: int,
    stride: int | Sequence[int] = 1,
    max_windows: int | None = None,
    seed: int = 0,
    mirror: bool = False,
) -> torch.Tensor:
    """(N, (window + 1) D) float64 windows of every clip, every `stride`-th (one stride, or one
    per clip), also mirrored left-right if `mirror`, capped at random."""
    strides = [stride] * len(motions) if isinstance(stride, int) else list(stride)
    parts = []
    for m, s in zip(motions, strides, strict=True):
        pose = featurizer.from_motion(m).pose
        parts.append(windows(pose, window)[::s])
        if mirror:
            parts.append(windows(mirror_poses(pose, featurizer), window)[::s])
    X = torch.cat(parts)
    if max_windows is not None and X.shape[0] > max_windows:
        idx = np.sort(np.random.default_rng(seed).choice(X.shape[0], max_windows, replace=False))
        X = X[torch.as_tensor(idx)]
    return X


def clip_strides(clips: Sequence[Clip], data_cfg: dict) -> int | list[int]:
    """The window stride of each clip: data_cfg's `stride`, or `focus_stride` for the clips of
    category `focus` (a whole-catalog base with one category weighted in)."""
    if not data_cfg.get("focus"):
        return data_cfg["stride"]
    focus = data_cfg.get("focus_stride", data_cfg["stride"])
    return [focus if c.category == data_cfg["focus"] else data_cfg["stride"] for c in clips]


def window_options(data: Mapping) -> dict:
    """The optional data_cfg keys set by a data config (conf/preset/recommended.yaml): `mirror`
    and `focus_stride` (with `focus`, the config's category). Empty when unset, so the paper's
    configuration keeps its cache keys."""
    out: dict = {}
    if data.get("mirror"):
        out["mirror"] = True
    if data.get("focus_stride") and int(data["focus_stride"]) != int(data["train_stride"]):
        out.update(focus=str(data["category"]), focus_stride=int(data["focus_stride"]))
    return out


@lru_cache(maxsize=1)
def _code_hash() -> str:
    """Hash of the source that fits a prior (the priors package, the featurizer, the ops it
    calls) and of what the training motions depend on: editing any of it invalidates cached
    priors."""
    root = Path(motionprior.__file__).parent
    fitting = sorted((root / "priors").glob("*.py")) + [root / "features.py", Path(__file__)]
    return code_hash(fitting, salt=code_hash(motion_sources()))


def prior_key(prior_cfg: dict, clips: Sequence[Clip], data_cfg: dict) -> str:
    """20 hex digits naming the prior fitted with `prior_cfg` on `clips` (in this order) with
    `data_cfg` (including its "featurizer" layout), their rigs' files and this code."""
    blob = json.dumps(
        {
            "prior": prior_cfg,
            "clips": [f"{c.key}:{c.sha256 or c.frames}" for c in clips],
            "rigs": {name: rig_hash(name) for name in sorted({c.skeleton for c in clips})},
            "data": data_cfg,
            "version": __version__,
            "code": _code_hash(),
        },
        sort_keys=True,
    )
    return hashlib.sha1(blob.encode()).hexdigest()[:20]


def fit_or_load(
    prior_cfg: dict | None,
    clips: Sequence[Clip],
    load_motions: Callable[[Sequence[Clip]], list[Motion]],
    data_cfg: dict,
    cache_dir: str | os.PathLike,
    on_iteration: Callable[[int, float], None] | None = None,
    featurizer: PoseFeaturizer | None = None,
    progress: bool = False,
) -> tuple[torch.nn.Module | None, PoseFeaturizer, dict]:
    """The fold's (prior, featurizer, info); fitted and cached unless already in the cache.

    prior_cfg:  {"name": ..., **options} or None (no prior: only the featurizer is built).
    data_cfg:   {"window", "stride", "max_windows", "fps", "seed"} and optionally "mirror",
                "focus", "focus_stride" (training_windows, clip_strides; absent keys leave the
                cache key as before).
    featurizer: the pose layout to fit on (default: the canonical one, `PoseFeaturizer.canonical`).
    progress:   a progress bar over the EM iterations of a fit.
    """
    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    featurizer = featurizer or PoseFeaturizer.canonical()
    layout = {"featurizer": featurizer.state_dict()}  # its joints and the fixed rotations
    key = prior_key(prior_cfg or {"name": "none"}, clips, {**data_cfg, **layout})
    meta_path, prior_path = cache / f"{key}.json", cache / f"{key}.prior"

    def cached() -> tuple[torch.nn.Module | None, PoseFeaturizer, dict] | None:
        if not (meta_path.exists() and (prior_cfg is None or prior_path.exists())):
            return None
        meta = json.loads(meta_path.read_text())
        feat = PoseFeaturizer.from_state_dict(meta["featurizer"])
        prior = load_prior(prior_path) if prior_cfg is not None else None
        return prior, feat, {**meta["info"], "cached": True, "key": key}

    if (found := cached()) is not None:  # the common case: no lock taken
        return found
    # Parallel jobs of a sweep (hydra/launcher=joblib, submitit) often need the same prior:
    # the first fits it under the key's lock file, the others wait for it and load its result
    with FileLock(cache / f"{key}.lock"):
        if (found := cached()) is not None:
            return found
        return _fit(
            prior_cfg,
            clips,
            load_motions,
            data_cfg,
            featurizer,
            on_iteration,
            progress,
            key,
            meta_path,
            prior_path,
        )


def _fit(
    prior_cfg: dict | None,
    clips: Sequence[Clip],
    load_motions: Callable[[Sequence[Clip]], list[Motion]],
    data_cfg: dict,
    featurizer: PoseFeaturizer,
    on_iteration: Callable[[int, float], None] | None,
    progress: bool,
    key: str,
    meta_path: Path,
    prior_path: Path,
) -> tuple[torch.nn.Module | None, PoseFeaturizer, dict]:
    """Fit the prior of `fit_or_load` and write it to the cache (prior file first, the
    metadata last: the metadata's presence means the entry is complete)."""
    motions = load_motions(clips)
    feat = featurizer
    info: dict = {
        "train_clips": len(clips),
        "train_frames": int(sum(m.num_frames for m in motions)),
    }
    prior = None
    if prior_cfg is not None:
        X = training_windows(
            motions,
            feat,
            data_cfg["window"],
            clip_strides(clips, data_cfg),
            data_cfg.get("max_windows"),
            data_cfg.get("seed", 0),
            mirror=bool(data_cfg.get("mirror", False)),
        )
        options = {k: v for k, v in prior_cfg.items() if k != "name"}
        t0 = time.perf_counter()
        prior = build_prior(prior_cfg["name"], **options).fit(
            X, on_iteration=on_iteration, verbose=progress
        )
        info.update(
            fit_seconds=time.perf_counter() - t0,
            train_windows=int(X.shape[0]),
            dim=int(X.shape[1]),
            # history is k-subspaces' own objective (its residual); this is a log-likelihood for all
            train_loglik=float(prior.train_loglik_),
            n_iter=int(getattr(prior, "n_iter_", len(prior.history))),
        )
        with atomic_path(prior_path) as tmp:
            prior.save(tmp)
    meta = {"featurizer": feat.state_dict(), "info": info, "prior": prior_cfg, "data": data_cfg}
    atomic_write(meta_path, json.dumps(meta))
    return prior, feat, {**info, "cached": False, "key": key}
