"""`motionprior-eval`: one evaluation job, or a Hydra multirun of them.

motionprior-eval prior=ppca data=golf data.db=whole markerset=full18
motionprior-eval -m prior=fa,ppca data=walking,golf data.db=self,whole
motionprior-eval experiment=paper         # the paper's tables (see conf/experiment)

The config is checked before any data is read (motionprior.config), the folds as soon as
the catalog is (a category too small for its folds): a bad option ends in one line and a
non-zero exit, and the failed job leaves no directory. A finished job prints its error and
where its metrics.json is. The work is motionprior.evaluate.evaluate(cfg); a sweep's jobs run
through Hydra's launcher (hydra/launcher=joblib on one machine, submitit_slurm on a cluster).
"""

from __future__ import annotations

import math
from pathlib import Path

import hydra
from omegaconf import DictConfig

from motionprior.cli.overrides import run_checked
from motionprior.cli.validate import (
    ConfigError,
    check_eval_config,
    checked,
    guard,
    hydra_run_dir,
)
from motionprior.data.paths import config_dir

PROG = "motionprior-eval"


@hydra.main(config_path=str(config_dir()), config_name="config", version_base="1.3")
def _app(cfg: DictConfig) -> float:
    out = hydra_run_dir()
    errors = (ConfigError, ValueError, FileNotFoundError)
    with guard(PROG, out, errors, cfg.paths.runs, results=("metrics.json",)):
        checked(check_eval_config, cfg)
        # imported here, not at the top, so that --help and a bad option answer at once
        from motionprior.evaluate import evaluate

        metrics = evaluate(cfg, out, PROG)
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


def main() -> None:
    """The console script: the overrides checked (one line, exit 2), then Hydra's app."""
    run_checked(PROG, "config", _app)


if __name__ == "__main__":
    main()
