"""`fit(cfg)`: fit a prior on a catalog selection and save it (the work of motionprior-fit).

Writes `prior.pt` (load with motionprior.priors.load_prior), `featurizer.json` (the pose
layout the prior's windows use: the one canonical layout, the root tilt and 21 joints; the
training clips, the EM history) and TensorBoard events with the objective per EM iteration,
into `cfg.out`. `exclude=` holds takes out of the fit (take ids, clip keys or motion files;
each clip's whole take goes). Bad options or data raise ConfigError.
"""

from __future__ import annotations

import json
from pathlib import Path

from omegaconf import DictConfig, OmegaConf
from torch.utils.tensorboard import SummaryWriter

from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.files import atomic_path, atomic_write
from motionprior.errors import ConfigError
from motionprior.evaluation.prior_cache import clip_strides, training_windows, window_options
from motionprior.evaluation.protocol import database_clips
from motionprior.features import PoseFeaturizer
from motionprior.inputs import held_out_keys
from motionprior.priors import build_prior, save_prior


def fit(cfg: DictConfig) -> Path:
    """Fit and save the prior of `cfg` (conf/fit.yaml, already checked); returns its folder."""
    out = Path(cfg.out)
    try:
        cat = Catalog.read(cfg.data.root, cfg.data.catalog)
    except (FileNotFoundError, ValueError) as e:  # a malformed catalog.csv
        raise ConfigError(str(e)) from None
    clips = database_clips(cat, cfg.data.category, cfg.data.db)
    if not clips:
        known = sorted({c.category for c in cat.clips})
        raise ConfigError(f"data.category={cfg.data.category}: no such category (known: {known})")
    excluded = held_out_keys(cat, cfg.get("exclude") or [])
    clips = [c for c in clips if c.key not in excluded]
    if not clips:
        raise ConfigError(f"exclude: no training clips left ({len(excluded)} clips held out)")
    if cfg.data.get("limit"):  # a quick try: the first clips of the selection, only those read
        clips = clips[: int(cfg.data.limit)]
    out.mkdir(parents=True, exist_ok=True)
    motions = load_canonical(cat, clips, cfg.data.fps, Path(cfg.paths.cache) / "motions")
    feat = PoseFeaturizer.canonical()
    extra = window_options(cfg.data)
    X = training_windows(
        motions,
        feat,
        cfg.recon.window,
        clip_strides(clips, {"stride": cfg.data.train_stride, **extra}),
        cfg.data.max_windows,
        cfg.seed,
        mirror=bool(extra.get("mirror")),
    )
    options = {
        k: v for k, v in OmegaConf.to_container(cfg.prior, resolve=True).items() if k != "name"
    }
    try:
        prior = build_prior(cfg.prior.name, **options)
    except (TypeError, ValueError) as e:  # an option the family does not take
        raise ConfigError(f"prior: {e}") from None
    held = f", {len(excluded)} held out" if excluded else ""
    print(
        f"fitting {cfg.prior.name} on {X.shape[0]} windows of {X.shape[1]} values "
        f"from {len(clips)} clips{held}"
    )
    writer = SummaryWriter(str(out / "tb"))
    # k-subspaces records its own objective (mean squared residual) per iteration, the others
    # their mean log-likelihood
    tag = "fit/mean_sq_residual" if cfg.prior.name == "ksubspaces" else "fit/mean_loglik"
    # verbose: a progress bar over the EM iterations
    prior.fit(X, verbose=True, on_iteration=lambda it, v: writer.add_scalar(tag, v, it))
    writer.add_scalar("fit/train_loglik", float(prior.train_loglik_), len(prior.history))
    writer.close()
    meta = {
        "featurizer": feat.state_dict(),
        "prior": OmegaConf.to_container(cfg.prior, resolve=True),
        "data": OmegaConf.to_container(cfg.data, resolve=True),
        "window": cfg.recon.window,
        "clips": [c.key for c in clips],
        "excluded": sorted(excluded),
        "train_windows": int(X.shape[0]),
        "history": [float(v) for v in prior.history],
        "train_loglik": float(prior.train_loglik_),
    }
    with atomic_path(out / "prior.pt") as tmp:  # self-describing: Prior.load(prior.pt)
        save_prior(prior, tmp, meta)
    atomic_write(out / "featurizer.json", json.dumps(meta, indent=1))  # for older readers
    stop = "converged" if prior.converged_ else "stopped at prior.max_iter"
    print(
        f"{prior.n_iter_} EM iterations ({stop}); training mean log-likelihood "
        f"{prior.train_loglik_:.3f}"
    )
    print(f"wrote {out / 'prior.pt'} (with featurizer.json; TensorBoard events in {out / 'tb'})")
    return out
