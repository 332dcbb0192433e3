"""Sweeps on Hydra's launchers: a tiny sweep through submitit_local (the Slurm launcher's code
path, without Slurm) and joblib, and the prior cache under concurrent jobs (a prior that two
jobs need is fitted once, the other job waits and loads it).

Real clips (two CMU walks at 30 Hz); the sweep is experiment=smoke cut to three jobs.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PRIOR = {"name": "isotropic", "n_components": 2, "max_iter": 3, "seed": 0}
DATA = {"fps": 30, "window": 1, "stride": 4, "max_windows": 500, "seed": 0}


def _slow_load(args):
    """What a job's fit loads (the two walks), slowly, counting the loads in `log`: a load
    happens only inside the fit, so the count is the number of fits."""
    root, keys, log, cache = args
    from motionprior.data.cache import load_canonical
    from motionprior.data.catalog import Catalog

    def load(clips):
        with open(log, "a") as f:
            f.write(f"{os.getpid()}\n")
        time.sleep(2.0)  # the other job asks meanwhile
        cat = Catalog.read(root)
        return load_canonical(cat, clips, 30, Path(cache) / "motions", progress=False)

    return load


def _job(root, keys, log, cache, barrier, out):
    import warnings

    from motionprior.data.catalog import Catalog
    from motionprior.evaluation.prior_cache import fit_or_load

    warnings.simplefilter("ignore")  # 3 EM steps do not converge: not what is tested
    cat = Catalog.read(root)
    clips = [c for c in cat.clips if c.key in keys]
    barrier.wait(timeout=120)  # both jobs ask at the same moment
    prior, _, info = fit_or_load(
        PRIOR, clips, _slow_load((root, keys, log, cache)), DATA, Path(cache) / "priors"
    )
    Path(out).write_text(
        json.dumps({"cached": info["cached"], "key": info["key"], "k": prior.n_components})
    )


def test_two_jobs_asking_for_one_prior_fit_it_once(data_dir, tmp_path):
    from motionprior.data.catalog import Catalog

    keys = [c.key for c in Catalog.read(data_dir).select(category="walking").clips[:2]]
    ctx = mp.get_context("spawn")  # as joblib's and submitit's workers: fresh interpreters
    barrier = ctx.Barrier(2)
    log, cache = tmp_path / "loads.txt", tmp_path / "cache"
    outs = [tmp_path / f"job{i}.json" for i in range(2)]
    procs = [
        ctx.Process(target=_job, args=(str(data_dir), keys, str(log), str(cache), barrier, str(o)))
        for o in outs
    ]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=300)
        assert p.exitcode == 0
    results = [json.loads(o.read_text()) for o in outs]
    assert len(log.read_text().split()) == 1  # one fit
    assert sorted(r["cached"] for r in results) == [False, True]  # the other loaded it
    assert results[0]["key"] == results[1]["key"] and results[0]["k"] == 2
    assert len(list((cache / "priors").glob("*.prior"))) == 1


@pytest.mark.parametrize("launcher", ["submitit_local", "joblib"])
def test_a_tiny_sweep_through_a_launcher(launcher, data_dir, tmp_path):
    """Three smoke-sized jobs (two priors and plain IK on the walks) through the launcher:
    every job's metrics.json, and the table reads them (the walking column)."""
    env = {**os.environ, "MOTIONPRIOR_DATA": str(data_dir), "OMP_NUM_THREADS": "1"}
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    cmd = [
        sys.executable,
        "-m",
        "motionprior.cli.evaluate",
        "experiment=smoke",
        f"hydra/launcher={launcher}",
        "markerset=sparse6",
        "data=walking",
        "data.db=self",
        "prior=fa,isotropic,none",
        "eval.progress=false",
        "eval.figures=false",
        f"paths.runs={tmp_path}",
        f"paths.cache={tmp_path / 'cache'}",
    ]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "validated against ConfigStore schema" not in r.stderr
    done = sorted((tmp_path / "smoke").glob("*/metrics.json"))
    assert len(done) == 3
    for path in done:
        m = json.loads(path.read_text())
        assert m["err_deg"] > 0 and m["job"]["markerset"] == "sparse6"
    if launcher == "submitit_local":  # the jobs ran through submitit (its logs and pickles)
        assert list((tmp_path / "smoke" / ".submitit").glob("*/*_result.pkl"))
    t = subprocess.run(
        [sys.executable, "-m", "motionprior.cli.tables", str(tmp_path / "smoke"), "--table"]
        + ["3-only"],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    # (it exits 1: the other categories' cells have no job in this sweep)
    assert re.search(r"\| Factor Analysis \| Self db \| \d+\.\d\d \|", t.stdout), t.stdout
