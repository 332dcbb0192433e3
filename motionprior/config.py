"""The configs' checks (conf/fit.yaml, config.yaml, reconstruct.yaml) and their resolvers.

Every check runs on the composed Hydra config before any data is loaded (and before torch is
imported), so a bad value or a missing file costs a second, not a fit: it raises ConfigError
with one line naming the option. The resolvers the configs use (`matched_sigma`,
`or_default`) are registered on import.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from motionprior.data.paths import config_dir
from motionprior.errors import ConfigError, existing_file

SOLVERS = ("gn", "lm", "batched", "summed", "each")
EVAL_GROUPS = ("take", "source")
EVAL_SKELETONS = ("subject", "template", "calibrated")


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


# -- single values -------------------------------------------------------------------------


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{key} must be a number, got {value!r}")
    return float(value)


def positive(key: str, value: Any, *, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if not _number(key, value) > 0:
        raise ConfigError(f"{key} must be positive, got {value!r}")


def non_negative(key: str, value: Any) -> None:
    if not _number(key, value) >= 0:
        raise ConfigError(f"{key} must be >= 0, got {value!r}")


def integer(key: str, value: Any, minimum: int = 1, *, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{key} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ConfigError(f"{key} must be an integer >= {minimum}, got {value}")


def one_of(key: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ConfigError(f"{key} must be one of {', '.join(choices)}; got {value!r}")


def fraction(key: str, value: Any) -> None:
    if not 0 <= _number(key, value) < 1:
        raise ConfigError(f"{key} must be in [0, 1), got {value!r}")


def boolean(key: str, value: Any) -> None:
    if not isinstance(value, bool):
        raise ConfigError(f"{key} must be true or false, got {value!r}")


# -- config groups -------------------------------------------------------------------------


def check_data(data: DictConfig) -> None:
    """data.*: the data root (with its catalog), database, rate and training-window options."""
    one_of("data.db", data.db, ("self", "whole"))
    root = Path(os.path.expanduser(str(data.root)))
    if not root.is_dir():
        raise ConfigError(
            f"data.root={data.root}: no such directory (the folder holding catalog.csv; "
            "set data.root=... or $MOTIONPRIOR_DATA)"
        )
    if data.get("catalog"):
        existing_file("data.catalog", data.catalog)
    elif not (root / "catalog.csv").is_file():
        raise ConfigError(f"data.root={data.root}: no catalog.csv in it")
    if not isinstance(data.category, str) or not data.category:
        raise ConfigError(f"data.category must be a category name, got {data.category!r}")
    positive("data.fps", data.fps)
    integer("data.train_stride", data.train_stride)
    integer("data.max_windows", data.max_windows, allow_none=True)
    integer("data.limit", data.get("limit"), allow_none=True)


def check_prior(prior: DictConfig) -> None:
    """prior.*: a known family (conf/prior/) and sane mixture options."""
    known = tuple(sorted(p.stem for p in (config_dir() / "prior").glob("*.yaml")))
    one_of("prior.name", prior.get("name"), known)
    if "n_components" in prior:
        integer("prior.n_components", prior.n_components)
    if "latent_dim" in prior:
        integer("prior.latent_dim", prior.latent_dim, minimum=0)
    if "max_iter" in prior:
        integer("prior.max_iter", prior.max_iter)
    for key in ("reg_covar", "tol"):
        if key in prior:
            non_negative(f"prior.{key}", prior[key])


def check_recon(recon: DictConfig) -> None:
    """recon.*: the MAP energy's sigmas and weights, and the solver's budget."""
    positive("recon.sigma_p", recon.sigma_p)
    positive("recon.sigma_r", recon.sigma_r)
    non_negative("recon.prior_weight", recon.prior_weight)
    integer("recon.window", recon.window, minimum=0)
    one_of("recon.solver", recon.solver, SOLVERS)
    for key in ("max_iter", "first_max_iter", "first_starts", "history_size"):
        integer(f"recon.{key}", recon[key])
    for key in ("tolerance_grad", "tolerance_change", "damping"):
        non_negative(f"recon.{key}", recon[key])
    one_of("recon.gradient", recon.gradient, ("analytic", "autograd"))
    one_of("recon.dtype", recon.dtype, ("float32", "float64"))
    if not (recon.device == "cpu" or str(recon.device).startswith("cuda")):
        raise ConfigError(f"recon.device must be cpu or cuda[:N], got {recon.device!r}")


def check_eval(ev: DictConfig) -> None:
    """eval.*: folds, test-clip selection, marker corruption, and the optional new keys."""
    folds = ev.folds
    if folds != "loo":
        if isinstance(folds, bool) or not isinstance(folds, int) or folds < 1:
            raise ConfigError(f"eval.folds must be a positive integer or 'loo', got {folds!r}")
    integer("eval.max_test_clips", ev.max_test_clips, allow_none=True)
    positive("eval.max_test_seconds", ev.max_test_seconds, allow_none=True)
    integer("eval.batch_size", ev.batch_size)
    non_negative("eval.noise_cm", ev.noise_cm)
    non_negative("eval.noise_deg", ev.noise_deg)
    fraction("eval.dropout", ev.dropout)
    integer("eval.burst_frames", ev.burst_frames)
    integer("eval.threads", ev.threads, allow_none=True)
    # keys another branch adds: checked when present
    if ev.get("group") is not None:
        one_of("eval.group", ev.group, EVAL_GROUPS)
    if ev.get("skeleton") is not None:
        one_of("eval.skeleton", ev.skeleton, EVAL_SKELETONS)
    if ev.get("dry_run") is not None:
        boolean("eval.dry_run", ev.dry_run)


def check_fit_config(cfg: DictConfig) -> None:
    """conf/fit.yaml."""
    check_data(cfg.data)
    check_prior(cfg.prior)
    if cfg.prior.name == "none":
        raise ConfigError("prior=none has nothing to fit (choose fa, ppca, ksubspaces, ...)")
    integer("recon.window", cfg.recon.window, minimum=0)


def check_eval_config(cfg: DictConfig) -> None:
    """conf/config.yaml (one evaluation job)."""
    check_data(cfg.data)
    check_prior(cfg.prior)
    check_recon(cfg.recon)
    check_eval(cfg.eval)


def check_reconstruct_config(cfg: DictConfig, in_memory: bool = False) -> None:
    """conf/reconstruct.yaml: inputs present, corruption and output options in range.
    in_memory: the recording `markers=` names is given in memory (no file to check)."""
    if bool(cfg.input) == bool(cfg.markers):
        raise ConfigError(
            "give exactly one input: input=<motion file .bvh|.amc> or markers=<recording .csv|.npz>"
        )
    for key in ("input", "markers", "reference", "skeleton", "prior_file", "asf"):
        if cfg[key] and not (in_memory and key == "markers"):
            existing_file(key, cfg[key])
    if not cfg.prior_file:  # the prior is fitted on catalog clips
        check_data(cfg.data)
        check_prior(cfg.prior)
    check_recon(cfg.recon)
    non_negative("noise_cm", cfg.noise_cm)
    non_negative("noise_deg", cfg.noise_deg)
    fraction("dropout", cfg.dropout)
    integer("burst_frames", cfg.burst_frames)
    positive("max_seconds", cfg.max_seconds, allow_none=True)
    positive("fps", cfg.fps, allow_none=True)
    positive("video_seconds", cfg.video_seconds, allow_none=True)
    integer("threads", cfg.threads, allow_none=True)
    if cfg.markers_up is not None and str(cfg.markers_up).lower() not in ("y", "z"):
        raise ConfigError(
            f"markers_up must be y or z (or null: the file's own), got {cfg.markers_up!r}"
        )
    if cfg.get("markers_units") is not None and str(cfg.markers_units) not in ("m", "cm", "mm"):
        raise ConfigError(f"markers_units must be m, cm or mm, got {cfg.markers_units!r}")
    integer("calibration_frames", cfg.get("calibration_frames"), allow_none=True)
    integer("calibration_rounds", cfg.get("calibration_rounds"), 0, allow_none=True)
    non_negative("calibration_prior_weight", cfg.get("calibration_prior_weight") or 0.0)
    integer("train.limit", cfg.train.limit, allow_none=True)


def checked(check: Callable[[DictConfig], None], cfg: DictConfig) -> None:
    """Run `check` on `cfg`, turning OmegaConf's own errors (a missing key, an interpolation
    that does not resolve) into ConfigError."""
    try:
        check(cfg)
    except OmegaConfBaseException as e:
        key = getattr(e, "full_key", None)
        raise ConfigError(f"{key + ': ' if key else ''}{str(e).splitlines()[0]}") from None
