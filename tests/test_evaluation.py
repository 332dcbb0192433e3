"""The evaluation pipeline: Hydra configs, one job end to end, TensorBoard, sweeps that resume,
and the paper's tables."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

import motionprior.cli.evaluate  # noqa: F401  (registers the config resolvers)
from motionprior.data import canonical
from motionprior.data.paths import config_dir
from motionprior.evaluation.job import run_job
from motionprior.evaluation.tables import collect, tables

TINY = [
    "data=golf",
    "data.fps=30",
    "data.max_windows=1500",
    "eval.max_test_clips=2",
    "eval.max_test_seconds=0.7",
    "eval.folds=2",
    "eval.progress=false",
    "++prior.n_components=2",  # ++: also valid for prior=none, which has no such key
    "++prior.max_iter=5",
    "recon.max_iter=6",
    "recon.first_max_iter=30",
]


def cfg_for(overrides: list[str], runs: Path):
    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        return compose("config", overrides=[*overrides, f"paths.runs={runs}"])


def test_configs_compose_for_every_group(tmp_path):
    cfg = cfg_for(
        ["prior=ppca", "prior.n_components=7", "data=jumping", "data.db=whole", "markerset=full18"],
        tmp_path,
    )
    assert cfg.prior.name == "ppca" and cfg.prior.n_components == 7
    assert cfg.data.category == "jumping" and cfg.data.db == "whole"
    assert len([m for part in cfg.markerset.parts.values() for m in part]) == 18
    assert cfg.paths.cache == f"{tmp_path}/cache"
    for prior in ("fa", "ppca", "ksubspaces", "isotropic", "diag", "full", "none"):
        assert cfg_for([f"prior={prior}"], tmp_path).prior.name == prior
    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        paper = compose("config", overrides=["experiment=paper"], return_hydra_config=True)
    params = paper.hydra.sweeper.params
    assert params.prior.split(",") == [
        "fa",
        "ppca",
        "ksubspaces",
        "isotropic",
        "diag",
        "full",
        "none",
    ]
    assert params.data.split(",") == ["walking", "jumping", "punching", "golf"]


@pytest.mark.parametrize(
    "experiment", sorted(p.stem for p in (config_dir() / "experiment").glob("*.yaml"))
)
def test_every_experiment_composes_to_a_runnable_config(experiment, tmp_path):
    """Each experiment file composes, resolves (including the noise-matched sigma of the
    robustness sweep) and keeps every group a group (not a string put over it)."""
    overrides = [f"experiment={experiment}"]
    if experiment == "robustness":
        overrides.append("+noise=2")
    cfg = cfg_for(overrides, tmp_path)
    resolved = OmegaConf.to_container(cfg, resolve=True)
    for group in ("prior", "data", "markerset", "recon", "eval", "paths"):
        assert isinstance(resolved[group], dict), group
    if experiment == "robustness":
        assert resolved["recon"]["sigma_p"] == pytest.approx(0.02)
        assert resolved["recon"]["sigma_r"] == pytest.approx(np.deg2rad(2.0))


def test_one_job_writes_metrics_csv_and_tensorboard(tmp_path, data_dir):
    cfg = cfg_for([*TINY, "prior=fa", "markerset=sparse6"], tmp_path)
    out = tmp_path / "job"
    m = run_job(cfg, out)
    for name in ("metrics.json", "per_joint.csv", "per_clip.csv", "config.yaml"):
        assert (out / name).exists(), name
    assert m["clips"] == 2 and m["frames"] > 0 and 0 < m["err_deg"] < 90
    assert set(m["per_joint_deg"]) == set(canonical.JOINTS)
    assert len(m["folds"]) == 2 and all(not f["cached"] for f in m["folds"])
    # TensorBoard: per-joint tags and the hparams summary, read back from the event file
    ea = EventAccumulator(str(out / "tb"), size_guidance={"scalars": 0, "images": 0})
    ea.Reload()
    tags = set(ea.Tags()["scalars"])
    assert {f"err_deg/{j}" for j in canonical.JOINTS} <= tags
    assert {f"err_cm/{j}" for j in canonical.JOINTS} <= tags
    assert abs(ea.Scalars("err_deg/l_knee")[0].value - m["per_joint_deg"]["l_knee"]) < 1e-4
    hp = ea.PluginTagToContent("hparams")
    assert "_hparams_/session_start_info" in hp
    start = hp["_hparams_/session_start_info"]
    assert b"golf" in start and b"sparse6" in start
    assert any(t.startswith("errors/per_joint_deg") for t in ea.Tags()["images"])

    # the same job again: skipped (done marker) -- it rewrites nothing, not even config.yaml
    def stamps() -> dict:  # files are written to a temporary name and renamed: a new inode
        return {f: (f.stat().st_ino, f.stat().st_mtime_ns) for f in out.iterdir() if f.is_file()}

    written = stamps()
    again = run_job(cfg, out)
    assert again == m and stamps() == written
    m2 = run_job(cfg_for([*TINY, "prior=fa", "markerset=full18"], tmp_path), tmp_path / "job2")
    assert all(f["cached"] for f in m2["folds"])


#: motionprior-eval, killed with SIGKILL at a fixed point when MP_TEST_KILL_AT_JOB=n: as the
#: n-th job of the sweep asks for its first prior (as an out-of-memory kill or a pulled plug
#: would stop it: no handler runs). The basic launcher runs the jobs in order, in-process.
KILLABLE_EVAL = """
import os, signal
import motionprior.evaluate as ev
import motionprior.evaluation.job as job
kill_at = int(os.environ.get("MP_TEST_KILL_AT_JOB", "0"))
jobs = [0]
real_run_job, real_fit_or_load = ev.run_job, job.fit_or_load
def run_job(cfg, out):
    jobs[0] += 1
    return real_run_job(cfg, out)
def fit_or_load(*args, **kwargs):
    if jobs[0] == kill_at:
        os.kill(os.getpid(), signal.SIGKILL)
    return real_fit_or_load(*args, **kwargs)
ev.run_job, job.fit_or_load = run_job, fit_or_load
from motionprior.cli.evaluate import main
main()
"""


def sweep(runs: Path, sweep_dir: Path, kill_at_job: int = 0) -> subprocess.CompletedProcess:
    script = runs / "killable_eval.py"
    runs.mkdir(parents=True, exist_ok=True)
    script.write_text(KILLABLE_EVAL)
    cmd = [
        sys.executable,
        str(script),
        "-m",
        *TINY,
        "prior=fa,isotropic,none",
        "markerset=sparse6",
        f"paths.runs={runs}",
        f"hydra.sweep.dir={sweep_dir}",
    ]
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "MP_TEST_KILL_AT_JOB": str(kill_at_job)}
    return subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)


def test_killed_sweep_resumes_and_gives_the_same_tables(tmp_path, data_dir):
    runs = tmp_path / "runs"
    killed = runs / "killed"
    p = sweep(runs, killed, kill_at_job=2)  # killed inside the second job (isotropic)
    assert p.returncode == -signal.SIGKILL, p.stderr.decode()[-2000:]
    done = {f: f.stat().st_mtime_ns for f in killed.rglob("metrics.json")}

    def priors(dirs) -> list[str]:  # the prior= item of each job folder's name
        return sorted(next(o for o in d.name.split(",") if o.startswith("prior=")) for d in dirs)

    assert priors(f.parent for f in done) == ["prior=fa"]  # exactly the first job finished
    started = [d for d in killed.iterdir() if (d / "config.yaml").exists()]
    assert priors(started) == ["prior=fa", "prior=isotropic"]  # the second left half-done
    resumed = sweep(runs, killed)
    assert resumed.returncode == 0, resumed.stderr.decode()[-2000:]
    after = {f: f.stat().st_mtime_ns for f in killed.rglob("metrics.json")}
    assert len(after) == 3
    assert all(after[f] == t for f, t in done.items())  # finished jobs were not redone
    assert sweep(runs, runs / "clean").returncode == 0  # uninterrupted, same cache
    a, b = tables(collect(killed), "3"), tables(collect(runs / "clean"), "3")
    assert a["table3"] == b["table3"]
    assert "Isotropic" in a["table3"][0]


def test_tables_average_em_seeds_with_their_spread(tmp_path, data_dir):
    """A tiny sweep over prior.seed: each cell is the mean of its seeds' jobs, printed with the
    sample std; one seed prints as before; the CSV carries the numbers."""
    runs = tmp_path / "runs"
    cmd = [
        sys.executable,
        "-m",
        "motionprior.cli.evaluate",
        "-m",
        *TINY,
        "prior=isotropic",
        "++prior.seed=0,1,2",
        "markerset=sparse6",
        f"paths.runs={runs}",
        f"hydra.sweep.dir={runs / 'seeds'}",
    ]
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    p = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    assert p.returncode == 0, p.stderr.decode()[-2000:]
    jobs = collect(runs / "seeds")
    assert sorted(j["seed"] for j in jobs) == [0, 1, 2]
    errs = [j["metrics"]["err_deg"] for j in jobs]
    assert len(set(errs)) > 1  # the seeds fit different priors
    md, csv_text = tables(jobs, "3-only")["table3"]
    mean, std = float(np.mean(errs)), float(np.std(errs, ddof=1))
    assert f"| Isotropic | Self db | — | — | — | {mean:.2f} ± {std:.3f} |" in md
    assert "over 3 EM seeds" in md
    row = next(r for r in csv_text.splitlines() if r.startswith("Isotropic,Self db"))
    assert abs(float(row.split(",")[5]) - mean) < 1e-12 and row.endswith(",3")
    one = tables([j for j in jobs if j["seed"] == 1], "3-only")["table3"][0]
    seed1 = next(j for j in jobs if j["seed"] == 1)["metrics"]["err_deg"]
    assert f"| {seed1:.2f} |" in one and "±" not in one and "seeds" not in one
