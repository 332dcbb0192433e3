"""Caches and resumes that never serve stale results.

A cached prior is keyed by everything its fit depends on (the rig files its clips were
retargeted with, the pose layout, the clips in order, the code); a cached motion by its rig
file; a finished evaluation job is reused only when its resolved config and code match.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_dir

from motionprior.data import rigs
from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.paths import config_dir
from motionprior.evaluation import job
from motionprior.evaluation.job import DONE, provenance, reusable, run_job
from motionprior.evaluation.prior_cache import fit_or_load, prior_key
from motionprior.features import PoseFeaturizer

PRIOR = {"name": "fa", "n_components": 2, "latent_dim": 2, "max_iter": 3, "seed": 0}
DATA = {"fps": 30, "window": 1, "stride": 4, "max_windows": 400, "seed": 0}


@pytest.fixture
def conf(tmp_path, monkeypatch) -> Path:
    """A private copy of the config tree (MOTIONPRIOR_CONF), its rigs read afresh."""
    copy = tmp_path / "conf"
    shutil.copytree(config_dir(), copy)
    monkeypatch.setenv("MOTIONPRIOR_CONF", str(copy))
    rigs.load_rig.cache_clear()
    yield copy
    rigs.load_rig.cache_clear()


def _cmu_walks(data_dir: Path):
    cat = Catalog.read(data_dir)
    return cat, cat.select(category="walking", skeleton="cmu-bvh-31").clips[:2]


def test_editing_a_rig_re_retargets_the_motion_and_refits_the_prior(conf, tmp_path, data_dir):
    cat, clips = _cmu_walks(data_dir)
    cache = tmp_path / "cache"

    def load(cl):
        return load_canonical(cat, cl, 30, cache / "motions", progress=False)

    def fit():
        return fit_or_load(PRIOR, clips, load, DATA, cache / "priors")

    _, _, first = fit()
    _, _, again = fit()
    assert not first["cached"] and again["cached"] and again["key"] == first["key"]
    before = load(clips[:1])[0]
    n_motions = len(list((cache / "motions").glob("*.npz")))

    # the rig's left-hand end point edited (the finger joint, not its end site): the same
    # clip retargets to another wrist rotation
    path = conf / "rig" / "cmu-bvh-31.yaml"
    rig = yaml.safe_load(path.read_text())
    rig["ends"]["l_wrist"] = "LeftHandIndex1"
    path.write_text(yaml.safe_dump(rig))
    rigs.load_rig.cache_clear()

    after = load(clips[:1])[0]
    assert len(list((cache / "motions").glob("*.npz"))) == n_motions + 1  # not the stale file
    l_wrist = before.skeleton.joint_names.index("l_wrist")
    assert abs(after.local_rotations[:, l_wrist] - before.local_rotations[:, l_wrist]).max() > 0.02
    _, _, edited = fit()
    assert not edited["cached"] and edited["key"] != first["key"]


def test_prior_key_covers_clip_order_and_the_layout_s_fixed_rotations(data_dir):
    _, clips = _cmu_walks(data_dir)
    base = prior_key(PRIOR, clips, DATA)
    assert prior_key(PRIOR, clips[::-1], DATA) != base  # the fit sees the clips in order
    feat = PoseFeaturizer.canonical()
    other = PoseFeaturizer.canonical()
    other.fixed[3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    with_layout = prior_key(PRIOR, clips, {**DATA, "featurizer": feat.state_dict()})
    assert with_layout != prior_key(PRIOR, clips, {**DATA, "featurizer": other.state_dict()})


TINY = [
    "data=golf",
    "data.fps=30",
    "eval.max_test_clips=1",
    "eval.max_test_seconds=0.3",
    "eval.folds=2",
    "eval.progress=false",
    "prior=none",
    "recon.max_iter=3",
    "recon.first_max_iter=10",
]


def _cfg(overrides: list[str], runs: Path):
    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        return compose("config", overrides=[*overrides, f"paths.runs={runs}"])


def test_a_finished_job_is_reused_only_with_its_config_and_code(tmp_path, monkeypatch):
    cfg = _cfg(TINY, tmp_path)
    out = tmp_path / "job"
    out.mkdir()
    (out / DONE).write_text(json.dumps({"err_deg": 1.5, "provenance": provenance(cfg)}))
    assert reusable(cfg, out) == {"err_deg": 1.5, "provenance": provenance(cfg)}
    # where it runs and how loudly do not matter; what it computes does
    assert reusable(_cfg([*TINY, "eval.threads=2", "eval.progress=true"], tmp_path), out)
    assert reusable(_cfg([*TINY, "recon.max_iter=4"], tmp_path), out) is None
    assert reusable(_cfg([*TINY, "eval.force=true"], tmp_path), out) is None
    monkeypatch.setattr(job, "job_code_hash", lambda: "edited-code")
    assert reusable(cfg, out) is None
    monkeypatch.undo()
    (out / DONE).write_text(json.dumps({"err_deg": 1.5}))  # written before the check existed
    assert reusable(cfg, out) is None


def test_a_code_change_reruns_a_table_job_and_an_identical_rerun_reuses(
    tmp_path, data_dir, monkeypatch, capsys
):
    cfg = _cfg([*TINY, f"data.root={data_dir}"], tmp_path)
    out = tmp_path / "job"
    first = run_job(cfg, out)
    stamp = (out / DONE).stat().st_ino, (out / DONE).stat().st_mtime_ns
    assert run_job(cfg, out) == first
    assert ((out / DONE).stat().st_ino, (out / DONE).stat().st_mtime_ns) == stamp  # reused
    monkeypatch.setattr(job, "job_code_hash", lambda: "edited-code")
    capsys.readouterr()
    rerun = run_job(cfg, out)
    assert "rerunning" in capsys.readouterr().out and "code" in rerun["provenance"]
    assert (out / DONE).stat().st_ino != stamp[0]  # written again
    assert rerun["provenance"]["code"] == "edited-code"
    assert rerun["err_deg"] == pytest.approx(first["err_deg"])
