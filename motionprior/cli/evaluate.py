"""`motionprior-eval`: one evaluation job, or a Hydra multirun of them.

motionprior-eval prior=ppca data=golf data.db=whole markerset=full18
motionprior-eval -m prior=fa,ppca data=walking,golf data.db=self,whole
motionprior-eval experiment=paper         # the paper's tables (see conf/experiment)

The config is checked before any data is read (motionprior.cli.validate), the folds as soon as
the catalog is (a category too small for its folds): a bad option ends in one line and a
non-zero exit, and the failed job leaves no directory. A finished job prints its error and
where its metrics.json is.
"""

from __future__ import annotations

import logging
import math
import warnings
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from motionprior.cli.validate import (
    ConfigError,
    check_eval_config,
    checked,
    guard,
    hydra_run_dir,
)
from motionprior.data.paths import config_dir

PROG = "motionprior-eval"


def matched_sigma(noise: float, floor: float, unit: str = "cm") -> float:
    """The likelihood's sigma for markers with `noise` (cm or deg) of noise: the noise itself in
    metres or radians (the MAP estimate under the true noise model), never under `floor`."""
    scale = 0.01 if unit == "cm" else math.pi / 180.0
    return max(float(floor), float(noise) * scale)


# conf/experiment/robustness.yaml: ${matched_sigma:${noise},0.002,cm}
OmegaConf.register_new_resolver("matched_sigma", matched_sigma, replace=True)
# conf/config.yaml: a job without overrides gets its own folder, not runs/single/ itself (where
# every other job's folder is)
OmegaConf.register_new_resolver("or_default", lambda v, d: v or d, replace=True)


def check_folds(cfg: DictConfig) -> list:
    """The job's folds (protocol.Split), from the catalog alone (no motion is loaded):
    ConfigError if the category has no clips or a fold would leave no training clips."""
    from motionprior.data.catalog import Catalog
    from motionprior.evaluation.job import job_splits
    from motionprior.evaluation.protocol import TooFewTrainingTakes

    try:
        return job_splits(cfg, Catalog.read(cfg.data.root, cfg.data.catalog))
    except TooFewTrainingTakes:
        return []  # not a mistake: the job marks its cell n/a (run_job writes why)
    except (FileNotFoundError, ValueError) as e:
        raise ConfigError(str(e)) from None


class _DropTips(logging.Filter):
    """Lightning's advertisements ("Tip: ... try installing litlogger") are not our output."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "Tip:" not in record.getMessage()


def quiet_lightning() -> None:
    """One copy of each Lightning message, without its tips or its LeafSpec deprecation."""
    import lightning  # noqa: F401  (it adds its own console handler on import)

    # Hydra's job logging already prints what propagates to the root logger: drop the second
    # copy that Lightning's own handler on "lightning" prints
    logging.getLogger("lightning").handlers.clear()
    logging.getLogger("lightning.pytorch.utilities.rank_zero").addFilter(_DropTips())
    warnings.filterwarnings("ignore", message=r".*LeafSpec.*", category=FutureWarning)


@hydra.main(config_path=str(config_dir()), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float:
    out = hydra_run_dir()
    errors = (ConfigError, ValueError, FileNotFoundError)
    with guard(PROG, out, errors, cfg.paths.runs, results=("metrics.json",)):
        checked(check_eval_config, cfg)
        splits = check_folds(cfg)
        if not (Path(out) / "metrics.json").exists() or cfg.eval.force:
            # what the (long, quiet) job is about to do: one prior per fold is fitted or loaded
            tests = sum(len(s.test) for s in splits)
            train = sorted({len(s.train) for s in splits}) or [0]
            fits = (
                "no prior to fit"
                if cfg.prior.name == "none"
                else f"a prior per fold on {train[0]}-{train[-1]} clips "
                f"(cached in {cfg.paths.cache})"
            )
            print(
                f"{PROG}: {cfg.prior.name} prior, {cfg.data.category} clips, db={cfg.data.db}, "
                f"{cfg.markerset.name} markers: {len(splits)} fold(s) over {tests} test clips, "
                + fits
            )
        quiet_lightning()
        from motionprior.evaluation.job import run_job

        # ValueError / FileNotFoundError from here on are the evaluation code's findings on the
        # data (a clip that will not load, a fold without training clips): one line too
        metrics = run_job(cfg, out)
    label = f"{cfg.prior.name} / {cfg.data.category} / {cfg.data.db} / {cfg.markerset.name}"
    if "err_deg" not in metrics:  # a dry run, or a cell this protocol cannot fill (n/a)
        what = metrics.get("skipped") or f"dry run: wrote {Path(out) / 'splits.json'}"
        print(f"{label}: {what}")
        return math.nan
    print(
        f"{label}: err_deg {metrics['err_deg']:.3f} (MPJPE {metrics['mpjpe_cm']:.2f} cm) "
        f"over {metrics['clips']} clips; wrote {Path(out) / 'metrics.json'}"
    )
    return float(metrics["err_deg"])


if __name__ == "__main__":
    main()
