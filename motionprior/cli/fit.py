"""`motionprior-fit prior=ppca data=walking`: fit a prior on a catalog selection and save it.

Writes `prior.pt` (self-describing: motionprior.Prior.load; the mixture alone with
motionprior.priors.load_prior), `featurizer.json` (the same metadata, for older readers) and
TensorBoard events with the log-likelihood per EM iteration, into `out` (default
<paths.runs>/priors/<prior>-<category>-<db>), and prints where.
The config is checked before any data is read (motionprior.config): a bad option ends in
one line and a non-zero exit, and a failed fit leaves no directory behind. The work is
motionprior.fit.fit(cfg).
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from motionprior.cli.overrides import run_checked
from motionprior.cli.validate import check_fit_config, checked, guard, hydra_run_dir
from motionprior.data.paths import config_dir

PROG = "motionprior-fit"


@hydra.main(config_path=str(config_dir()), config_name="fit", version_base="1.3")
def _app(cfg: DictConfig) -> None:
    with guard(PROG, hydra_run_dir(), runs_root=cfg.paths.runs, results=("prior.pt",)):
        checked(check_fit_config, cfg)
        # imported here, not at the top, so that --help and a bad option answer at once
        from motionprior.fit import fit

        fit(cfg)


def main() -> None:
    """The console script: the overrides checked (one line, exit 2), then Hydra's app."""
    run_checked(PROG, "fit", _app)


if __name__ == "__main__":
    main()
