"""The evaluation pipeline: Hydra configs, one job end to end, TensorBoard, sweeps that resume,
and the paper's tables."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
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


def sweep(runs: Path, sweep_dir: Path) -> subprocess.Popen:
    cmd = [
        sys.executable,
        "-m",
        "motionprior.cli.evaluate",
        "-m",
        *TINY,
        "prior=fa,isotropic,none",
        "markerset=sparse6",
        f"paths.runs={runs}",
        f"hydra.sweep.dir={sweep_dir}",
    ]
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)


def test_killed_sweep_resumes_and_gives_the_same_tables(tmp_path, data_dir):
    runs = tmp_path / "runs"
    killed = runs / "killed"
    p = sweep(runs, killed)
    deadline = time.time() + 300
    while time.time() < deadline and len(list(killed.rglob("metrics.json"))) < 1:
        time.sleep(0.5)
        assert p.poll() is None, p.stderr.read().decode()[-2000:]
    p.send_signal(signal.SIGKILL)
    p.wait()
    done = {f: f.stat().st_mtime_ns for f in killed.rglob("metrics.json")}
    assert 1 <= len(done) < 3
    assert sweep(runs, killed).wait() == 0  # resume
    after = {f: f.stat().st_mtime_ns for f in killed.rglob("metrics.json")}
    assert len(after) == 3
    assert all(after[f] == t for f, t in done.items())  # finished jobs were not redone
    assert sweep(runs, runs / "clean").wait() == 0  # uninterrupted, same cache
    a, b = tables(collect(killed), "3"), tables(collect(runs / "clean"), "3")
    assert a["table3"] == b["table3"]
    assert "Isotropic" in a["table3"][0]
