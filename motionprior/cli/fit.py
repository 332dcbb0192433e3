"""`motionprior-fit prior=ppca data=walking`: fit a prior on a catalog selection and save it.

Writes `prior.pt` (load with motionprior.priors.load_prior), `featurizer.json` (the pose
layout the prior's windows use) and TensorBoard events with the log-likelihood per EM
iteration, into `out` (default runs/priors/<prior>-<category>-<db>), and prints where.
The config is checked before any data is read (motionprior.cli.validate): a bad option ends in
one line and a non-zero exit, and a failed fit leaves no directory behind.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from motionprior.cli.validate import ConfigError, check_fit_config, checked, guard, hydra_run_dir
from motionprior.data.paths import config_dir

PROG = "motionprior-fit"


@hydra.main(config_path=str(config_dir()), config_name="fit", version_base="1.3")
def main(cfg: DictConfig) -> None:
    with guard(PROG, hydra_run_dir(), runs_root=cfg.paths.runs, results=("prior.pt",)):
        checked(check_fit_config, cfg)
        fit(cfg)


def fit(cfg: DictConfig) -> Path:
    """Fit and save the prior of `cfg` (conf/fit.yaml, already checked); returns its folder."""
    from torch.utils.tensorboard import SummaryWriter

    from motionprior.data.cache import load_canonical
    from motionprior.data.catalog import Catalog
    from motionprior.evaluation.prior_cache import clip_strides, training_windows, window_options
    from motionprior.features import PoseFeaturizer
    from motionprior.priors import build_prior

    out = Path(cfg.out)
    try:
        cat = Catalog.read(cfg.data.root, cfg.data.catalog)
    except (FileNotFoundError, ValueError) as e:  # a malformed catalog.csv
        raise ConfigError(str(e)) from None
    clips = cat.clips if cfg.data.db == "whole" else cat.select(category=cfg.data.category).clips
    if not clips:
        known = sorted({c.category for c in cat.clips})
        raise ConfigError(f"data.category={cfg.data.category}: no such category (known: {known})")
    out.mkdir(parents=True, exist_ok=True)
    motions = load_canonical(cat, clips, cfg.data.fps, Path(cfg.paths.cache) / "motions")
    feat = PoseFeaturizer.fit(motions)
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
    writer = SummaryWriter(str(out / "tb"))
    # k-subspaces records its own objective (mean squared residual) per iteration, the others
    # their mean log-likelihood
    tag = "fit/mean_sq_residual" if cfg.prior.name == "ksubspaces" else "fit/mean_loglik"
    print(
        f"fitting {cfg.prior.name} on {X.shape[0]} windows of {X.shape[1]} values "
        f"from {len(clips)} clips"
    )
    try:
        prior = build_prior(cfg.prior.name, **options)
    except (TypeError, ValueError) as e:  # an option the family does not take
        raise ConfigError(f"prior: {e}") from None
    # verbose: a progress bar over the EM iterations
    prior.fit(X, verbose=True, on_iteration=lambda it, v: writer.add_scalar(tag, v, it))
    writer.add_scalar("fit/train_loglik", float(prior.train_loglik_), len(prior.history))
    writer.close()
    tmp = out / f".prior.pt.tmp{os.getpid()}"
    prior.save(tmp)
    os.replace(tmp, out / "prior.pt")
    meta = {
        "featurizer": feat.state_dict(),
        "prior": OmegaConf.to_container(cfg.prior, resolve=True),
        "data": OmegaConf.to_container(cfg.data, resolve=True),
        "window": cfg.recon.window,
        "clips": [c.key for c in clips],
        "train_windows": int(X.shape[0]),
        "history": [float(v) for v in prior.history],
        "train_loglik": float(prior.train_loglik_),
    }
    (out / "featurizer.json").write_text(json.dumps(meta, indent=1))
    stop = "converged" if prior.converged_ else "stopped at prior.max_iter"
    print(
        f"{prior.n_iter_} EM iterations ({stop}); training mean log-likelihood "
        f"{prior.train_loglik_:.3f}"
    )
    print(f"wrote {out / 'prior.pt'} (with featurizer.json; TensorBoard events in {out / 'tb'})")
    return out


if __name__ == "__main__":
    main()
