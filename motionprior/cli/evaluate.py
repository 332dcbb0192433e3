"""`motionprior-eval`: one evaluation job, or a Hydra multirun of them.

motionprior-eval prior=ppca data=golf data.db=whole markerset=full18
motionprior-eval -m prior=fa,ppca data=walking,golf data.db=self,whole
motionprior-eval experiment=table3        # the paper's Table 3 sweep (see conf/experiment)
"""

from __future__ import annotations

import math

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from motionprior.paths import config_dir


def matched_sigma(noise: float, floor: float, unit: str = "cm") -> float:
    """The likelihood's sigma for markers with `noise` (cm or deg) of noise: the noise itself in
    metres or radians (the MAP estimate under the true noise model), never under `floor`."""
    scale = 0.01 if unit == "cm" else math.pi / 180.0
    return max(float(floor), float(noise) * scale)


# conf/experiment/robustness.yaml: ${matched_sigma:${noise},0.002,cm}
OmegaConf.register_new_resolver("matched_sigma", matched_sigma, replace=True)


@hydra.main(config_path=str(config_dir()), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float:
    from motionprior.evaluation.job import run_job

    metrics = run_job(cfg, HydraConfig.get().runtime.output_dir)
    return float(metrics.get("err_deg", math.nan))  # NaN: a dry run, or a cell marked n/a


if __name__ == "__main__":
    main()
