"""Every CLI checks its config before loading data: one line naming the option, a non-zero
exit, no traceback, no run directory left behind (motionprior/cli/validate.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import open_dict

import motionprior.cli.evaluate  # noqa: F401  (registers the config resolvers)
from motionprior.cli.validate import (
    ConfigError,
    check_eval_config,
    check_fit_config,
    check_reconstruct_config,
    guard,
)
from motionprior.data.paths import config_dir

REPO = Path(__file__).resolve().parents[1]
WALK = "TMoCo__InverseKinematics/bvh/02_01.bvh"


def composed(name: str, overrides: list[str]):
    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        return compose(name, overrides=overrides)


@pytest.mark.parametrize(
    "overrides, words",
    [
        (["data.db=everything"], "data.db must be one of self, whole; got 'everything'"),
        (["data.root=/nonexistent"], "data.root=/nonexistent: no such directory"),
        (["eval.folds=0"], "eval.folds must be a positive integer or 'loo', got 0"),
        (["eval.folds=two"], "eval.folds must be a positive integer or 'loo'"),
        (["prior.n_components=-3"], "prior.n_components must be an integer >= 1, got -3"),
        (["prior.latent_dim=1.5"], "prior.latent_dim must be an integer >= 0"),
        (["recon.sigma_p=-1"], "recon.sigma_p must be positive, got -1"),
        (["recon.solver=newton"], "recon.solver must be one of gn, lm, batched"),
        (["eval.dropout=1"], "eval.dropout must be in [0, 1)"),
        (["eval.max_test_seconds=0"], "eval.max_test_seconds must be positive"),
        (["data.fps=0"], "data.fps must be positive"),
        (["eval.group=clip"], "eval.group must be one of take, source; got 'clip'"),
        (["eval.skeleton=own"], "eval.skeleton must be one of subject, template"),
        (["eval.dry_run=maybe"], "eval.dry_run must be true or false, got 'maybe'"),
    ],
)
def test_eval_config_errors_name_the_option(overrides, words, data_dir):
    cfg = composed("config", [f"data.root={data_dir}", *overrides])
    with pytest.raises(ConfigError) as info:
        check_eval_config(cfg)
    assert words in str(info.value)
    assert "\n" not in str(info.value)


def test_valid_eval_configs_pass(data_dir):
    for overrides in (
        [],
        ["eval.folds=1"],  # one fold is valid (whether the category allows it is the data's say)
        ["eval.folds=loo", "prior=none"],
        ["eval.group=source", "eval.skeleton=template", "eval.dry_run=true"],
        ["experiment=paper"],
        ["experiment=smoke"],
    ):
        check_eval_config(composed("config", [f"data.root={data_dir}", *overrides]))


def test_fit_and_reconstruct_configs(data_dir, tmp_path):
    with pytest.raises(ConfigError, match="prior=none has nothing to fit"):
        check_fit_config(composed("fit", [f"data.root={data_dir}", "prior=none"]))
    check_fit_config(composed("fit", [f"data.root={data_dir}"]))
    clip = str(data_dir / WALK)
    cases = {
        "recon.sigma_p=-1": "recon.sigma_p must be positive",
        "threads=0": "threads must be an integer >= 1",
        f"reference={tmp_path / 'no.bvh'}": f"reference={tmp_path / 'no.bvh'}: no such file",
        "noise_cm=-2": "noise_cm must be >= 0",
        "markers_up=x": "markers_up must be y or z",
    }
    for override, words in cases.items():
        cfg = composed("reconstruct", [f"data.root={data_dir}", f"input={clip}", override])
        with pytest.raises(ConfigError) as info:
            check_reconstruct_config(cfg)
        assert words in str(info.value), override
    # a saved prior needs no catalog: data.root is not checked then
    prior = tmp_path / "prior.pt"
    prior.write_bytes(b"")
    cfg = composed(
        "reconstruct", ["data.root=/nonexistent", f"input={clip}", f"prior_file={prior}"]
    )
    check_reconstruct_config(cfg)
    with open_dict(cfg):
        cfg.prior_file = None
    with pytest.raises(ConfigError, match="data.root=/nonexistent"):
        check_reconstruct_config(cfg)


def test_guard_removes_only_a_fresh_run_directory(tmp_path, capsys):
    runs = tmp_path / "runs"
    fresh = runs / "single" / "job"
    (fresh / ".hydra").mkdir(parents=True)
    with pytest.raises(SystemExit) as info, guard("prog", fresh, runs_root=runs):
        raise ConfigError("eval.folds must be a positive integer or 'loo', got 0")
    assert info.value.code == 2
    assert capsys.readouterr().err == (
        "prog: error: eval.folds must be a positive integer or 'loo', got 0\n"
    )
    assert not runs.exists()  # the job folder and its parents left empty are gone
    done = runs / "single" / "done"
    (done / ".hydra").mkdir(parents=True)
    (done / "metrics.json").write_text("{}")  # a finished run's result: never removed
    with pytest.raises(SystemExit), guard("prog", done, runs_root=runs):
        raise ConfigError("bad")
    assert (done / "metrics.json").is_file()
    # a fit that fails half-way (TensorBoard events, no prior.pt) leaves nothing; one that
    # fails after writing its result keeps it
    for wrote_result in (False, True):
        fit = runs / "priors" / f"fa-{wrote_result}"
        (fit / ".hydra").mkdir(parents=True)
        with pytest.raises(RuntimeError), guard("prog", fit, runs_root=runs, results=("prior.pt",)):
            (fit / "tb").mkdir()
            if wrote_result:
                (fit / "prior.pt").write_bytes(b"")
            raise RuntimeError("killed")
        assert fit.exists() == wrote_result


def _env() -> dict:
    e = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    e["PYTHONPATH"] = str(REPO)
    return e


def test_clis_fail_in_one_line_and_leave_no_directory(data_dir, tmp_path):
    """The command lines themselves, in parallel (most of each run is starting Python)."""
    clip = data_dir / WALK
    cases = {
        "fit db": ("fit", ["data.db=everything"], "data.db must be one of self, whole"),
        "fit root": ("fit", ["data.root=/nonexistent"], "data.root=/nonexistent: no such"),
        "fit K": ("fit", ["prior.n_components=-3"], "prior.n_components must be an integer"),
        "eval db": ("evaluate", ["data.db=everything"], "data.db must be one of self, whole"),
        "eval root": ("evaluate", ["data.root=/nonexistent"], "data.root=/nonexistent: no such"),
        "eval folds 0": ("evaluate", ["eval.folds=0"], "eval.folds must be a positive integer"),
        "eval folds 1": (  # known once the catalog is read: punching has too few clips
            "evaluate",
            ["eval.folds=1", "data=punching"],
            "fold 0 of punching/self leaves 0 training take(s)",
        ),
        "eval K": ("evaluate", ["prior.n_components=-3"], "prior.n_components must be an integer"),
        "recon sigma": (
            "reconstruct",
            [f"input={clip}", "recon.sigma_p=-1"],
            "recon.sigma_p must be positive, got -1",
        ),
        "recon file": ("reconstruct", ["markers=/nonexistent/take.csv"], "markers=/nonexistent"),
    }
    runs = {name: tmp_path / name.replace(" ", "_") for name in cases}
    procs = {
        name: subprocess.Popen(
            [
                sys.executable,
                "-m",
                f"motionprior.cli.{module}",
                *(["data.root=" + str(data_dir)] if "root" not in name else []),
                *args,
                f"paths.runs={runs[name]}",
            ],
            cwd=tmp_path,
            env=_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for name, (module, args, _) in cases.items()
    }
    prog = {"fit": "motionprior-fit", "evaluate": "motionprior-eval"}
    for name, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=180)
        module, _, words = cases[name]
        lines = stderr.strip().splitlines()
        assert proc.returncode == 2, (name, stdout, stderr)
        assert "Traceback" not in stdout + stderr, (name, stderr)
        assert len(lines) == 1, (name, stderr)
        assert lines[0].startswith(f"{prog.get(module, 'motionprior-' + module)}: error: "), lines
        assert words in lines[0], (name, lines[0])
        assert not runs[name].exists(), (name, sorted(runs[name].rglob("*")))
    assert not (tmp_path / "runs").exists()  # nothing under the default runs/ either


def test_help_says_what_the_options_are(tmp_path):
    """--help: our usage, options and examples, not Hydra's page and a dump of nulls."""
    procs = {
        prog: subprocess.Popen(
            [sys.executable, "-m", f"motionprior.cli.{module}", "--help"],
            cwd=tmp_path,
            env=_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for prog, module in (
            ("motionprior-fit", "fit"),
            ("motionprior-eval", "evaluate"),
            ("motionprior-reconstruct", "reconstruct"),
        )
    }
    for prog, proc in procs.items():
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
        assert out.startswith(f"{prog}: ") and f"Usage: {prog}" in out, out[:300]
        assert "Examples:" in out and "powered by Hydra" not in out and ": null" not in out
    assert not any(tmp_path.iterdir())  # --help runs nothing and writes nothing


@pytest.mark.parametrize("name", ["config", "fit", "reconstruct"])
def test_paths_stay_out_of_run_folder_names(name):
    """data.root=/abs/path must not nest folders in runs/single/<overrides>/ (or any conf's)."""
    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        cfg = compose(name, overrides=["data.root=/abs/data"], return_hydra_config=True)
    excluded = set(cfg.hydra.job.config.override_dirname.exclude_keys)
    assert {"data.root", "data.catalog", "paths.runs", "paths.cache", "out"} <= excluded
    assert cfg.hydra.job_logging.handlers.keys() == {"console"}  # no empty <job>.log file
