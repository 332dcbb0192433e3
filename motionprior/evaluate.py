"""`evaluate(cfg)`: one evaluation job (the work of motionprior-eval, one per sweep point).

The job's folds are checked from the catalog alone before anything is loaded (a category too
small for its folds is a ConfigError), then evaluation.job.run_job fits or loads a prior per
fold (evaluation.prior_cache: shared by the jobs of a sweep, safe under parallel jobs) and
reconstructs the held-out clips; returns its metrics (metrics.json).
"""

from __future__ import annotations

import logging
import os
import warnings
from pathlib import Path

import lightning
from omegaconf import DictConfig

from motionprior.data.catalog import Catalog
from motionprior.errors import ConfigError
from motionprior.evaluation.job import DONE, job_splits, run_job
from motionprior.evaluation.protocol import Split, TooFewTrainingTakes

log = logging.getLogger(__name__)


def check_folds(cfg: DictConfig) -> list[Split]:
    """The job's folds, from the catalog alone (no motion is loaded): ConfigError if the
    category has no clips or a fold would leave no training clips."""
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
    # Hydra's job logging already prints what propagates to the root logger: drop the second
    # copy that Lightning's own handler on "lightning" (added on import) prints
    logging.getLogger(lightning.__name__).handlers.clear()
    logging.getLogger("lightning.pytorch.utilities.rank_zero").addFilter(_DropTips())
    warnings.filterwarnings("ignore", message=r".*LeafSpec.*", category=FutureWarning)


def describe(cfg: DictConfig, splits: list[Split]) -> str:
    """What the (long, quiet) job is about to do: one prior per fold fitted or loaded."""
    tests = sum(len(s.test) for s in splits)
    train = sorted({len(s.train) for s in splits}) or [0]
    fits = (
        "no prior to fit"
        if cfg.prior.name == "none"
        else f"a prior per fold on {train[0]}-{train[-1]} clips (cached in {cfg.paths.cache})"
    )
    return (
        f"{cfg.prior.name} prior, {cfg.data.category} clips, db={cfg.data.db}, "
        f"{cfg.markerset.name} markers: {len(splits)} fold(s) over {tests} test clips, " + fits
    )


def evaluate(cfg: DictConfig, out: str | os.PathLike, prog: str = "motionprior-eval") -> dict:
    """Run the job `cfg` (conf/config.yaml, already checked) into `out`; returns its metrics.
    A finished job (its metrics.json there) is not run again unless eval.force."""
    splits = check_folds(cfg)
    if not (Path(out) / DONE).exists() or cfg.eval.force:
        print(f"{prog}: {describe(cfg, splits)}")
    quiet_lightning()
    # ValueError / FileNotFoundError from here on are the evaluation code's findings on the
    # data (a clip that will not load, a fold without training clips)
    return run_job(cfg, out)
