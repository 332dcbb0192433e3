"""One evaluation job: one prior x category x database x markerset, over all its folds.

Writes into its run directory: `config.yaml` (resolved), `splits.json` (every fold's test and
training clip keys, written before anything is loaded), `metrics.json` (summary, per joint,
per clip, per fold), `per_joint.csv`, `per_clip.csv` and TensorBoard events under `tb/`.
`metrics.json` is written last and atomically, with the hash of the job's resolved config and
of the code and rig files it ran on (`provenance`): a rerun of a sweep reuses a finished job
only when both match, and reruns it (saying why) when either changed or the file predates the
check. `eval.dry_run=true` writes `config.yaml` and `splits.json` only.

Protocol (stated oracles): folds hold out whole takes (or sources, `eval.group=source`); the
pose layout is the canonical body's 21 joints, fitted on no data; the solver is given the test
clip's own skeleton (`eval.skeleton=subject`, the paper's oracle) or a template body scaled to
the clip's markers (`eval.skeleton=template`, what a user without the subject's bones gets),
or the body and tracker mountings calibrated on the clip's first seconds
(`eval.skeleton=calibrated`, trackers strapped off-joint: motionprior.evaluation.calibrated).
"""

from __future__ import annotations

import csv
import hashlib
import json
import logging
import os
import time
from pathlib import Path

import lightning as L
import numpy as np
import torch
from lightning.pytorch.loggers import TensorBoardLogger
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader

from motionprior.data import canonical
from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.files import atomic_write, code_hash
from motionprior.data.io import save_bvh
from motionprior.data.motion import Motion
from motionprior.evaluation.calibrated import calibrated_item
from motionprior.evaluation.corruption import corrupt_markers
from motionprior.evaluation.lightning_module import (
    LengthBatches,
    ReconstructionEvaluator,
    TestItem,
    TestSequences,
    collate,
)
from motionprior.evaluation.prior_cache import fit_or_load, window_options
from motionprior.evaluation.protocol import (
    Split,
    TooFewTrainingTakes,
    check_disjoint,
    make_splits,
)
from motionprior.features import PoseFeaturizer
from motionprior.recon.markers import markerset_from_dict, synthesize_markers
from motionprior.recon.reconstructor import ReconConfig, Reconstructor
from motionprior.recon.template import template_skeleton

log = logging.getLogger(__name__)
DONE = "metrics.json"
# config keys that change where or how loudly a job runs, not what it computes
_NOT_IDENTITY = {"paths": None, "eval": ("force", "progress", "threads", "dry_run")}


def config_hash(cfg: DictConfig) -> str:
    """SHA-1 (16 hex) of the resolved config, less the keys that do not change the result
    (paths, eval.force / progress / threads / dry_run)."""
    c = OmegaConf.to_container(cfg, resolve=True)
    for group, keys in _NOT_IDENTITY.items():
        if keys is None:
            c.pop(group, None)
        else:
            for k in keys:
                c.get(group, {}).pop(k, None)
    return hashlib.sha1(json.dumps(c, sort_keys=True, default=str).encode()).hexdigest()[:16]


def job_code_hash() -> str:
    """Hash of every source file of the package and of the config tree's rig and markerset
    files (a job's numbers depend on all of them)."""
    from motionprior.data.paths import config_dir

    root = Path(__file__).resolve().parents[1]  # motionprior/
    conf = config_dir()
    files = sorted(root.rglob("*.py")) + sorted(root.rglob("*.yaml"))
    files += sorted((conf / "rig").glob("*.yaml")) + sorted((conf / "markerset").glob("*.yaml"))
    return code_hash(files)


def provenance(cfg: DictConfig) -> dict:
    """What a finished job must match to be reused: its config's and its code's hashes."""
    return {"config": config_hash(cfg), "code": job_code_hash()}


def reusable(cfg: DictConfig, out_dir: str | os.PathLike) -> dict | None:
    """The finished job's metrics at `out_dir` when they were made by this config and this
    code; None (and the reason logged and printed) when the job must run again."""
    done = Path(out_dir) / DONE
    if not done.exists() or cfg.eval.force or cfg.eval.dry_run:
        return None
    try:
        found = json.loads(done.read_text())
    except ValueError:
        found = {}
    was, now = found.get("provenance") or {}, provenance(cfg)
    if was == now:
        log.info("already done: %s", done)
        return found
    why = [k for k in ("config", "code") if was.get(k) != now[k]]
    print(
        f"rerunning {out_dir}: its metrics.json was made with another "
        + (" and ".join(why) if was else "version (no provenance recorded)"),
        flush=True,
    )
    return None


def prior_config(cfg: DictConfig) -> dict | None:
    p = OmegaConf.to_container(cfg.prior, resolve=True)
    return None if p["name"] == "none" else p


def data_config(cfg: DictConfig) -> dict:
    return {
        "fps": cfg.data.fps,
        "window": cfg.recon.window,
        "stride": cfg.data.train_stride,
        "max_windows": cfg.data.max_windows,
        "seed": cfg.eval.seed,
        **window_options(cfg.data),
    }


def job_hparams(cfg: DictConfig) -> dict:
    """What identifies a job in tables and TensorBoard."""
    return {
        "prior": cfg.prior.name,
        "n_components": cfg.prior.get("n_components", 0),
        "latent_dim": cfg.prior.get("latent_dim", 0),
        "category": cfg.data.category,
        "db": cfg.data.db,
        "markerset": cfg.markerset.name,
        "fps": cfg.data.fps,
        "window": cfg.recon.window,
        "solver": cfg.recon.solver,
        "noise_cm": cfg.eval.noise_cm,
        "dropout": cfg.eval.dropout,
        "group": cfg.eval.group,
        "skeleton": cfg.eval.skeleton,
    }


def job_splits(cfg: DictConfig, cat: Catalog) -> list[Split]:
    """The job's folds, from its config and the catalog alone (no motion is loaded)."""
    return make_splits(
        cat,
        cfg.data.category,
        cfg.data.db,
        cfg.eval.folds,
        cfg.eval.max_test_clips,
        cfg.eval.seed,
        group=cfg.eval.group,
        min_train_takes=cfg.eval.min_train_takes,
    )


def run_job(cfg: DictConfig, out_dir: str | os.PathLike) -> dict:
    """Run the job `cfg` (or reuse it, if done with the same config and code); returns its
    metrics."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    done = out / DONE
    if (found := reusable(cfg, out)) is not None:
        return found
    prov = provenance(cfg)  # of the code this run starts with
    t_start = time.perf_counter()
    torch.set_num_threads(int(cfg.eval.threads) if cfg.eval.threads else torch.get_num_threads())
    atomic_write(out / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    cat = Catalog.read(cfg.data.root, cfg.data.catalog)
    cache = Path(cfg.paths.cache)
    hparams = job_hparams(cfg)
    try:
        splits = job_splits(cfg, cat)
    except TooFewTrainingTakes as e:
        # the cell has no answer under this protocol: say so in the table, not a crash
        skipped = {
            "job": hparams,
            "skipped": str(e),
            "joints": list(canonical.JOINTS[1:]),
            "provenance": prov,
        }
        atomic_write(out / "splits.json", json.dumps({"folds": [], "skipped": str(e)}))
        if not cfg.eval.dry_run:
            atomic_write(done, json.dumps(skipped, indent=1))
        print(f"skipped: {e}")
        return skipped
    check_disjoint(splits)
    atomic_write(
        out / "splits.json",
        json.dumps({"group": cfg.eval.group, "folds": [s.as_dict() for s in splits]}, indent=1),
    )
    if cfg.eval.dry_run:
        return {"job": hparams, "dry_run": True, "folds": len(splits)}

    def load(clips):
        return load_canonical(
            cat, clips, cfg.data.fps, cache / "motions", progress=cfg.eval.progress
        )

    markerset = markerset_from_dict(OmegaConf.to_container(cfg.markerset, resolve=True))
    recon_cfg = ReconConfig(**OmegaConf.to_container(cfg.recon, resolve=True))
    rng = np.random.default_rng(cfg.eval.seed)
    # One pose layout for every job (all 21 joints; fitted on no clips, so no test clip shapes
    # it), so that all folds' sequences are reconstructed in one batch, each with its prior.
    feat = PoseFeaturizer.canonical()
    priors, items, folds_info = [], [], []
    for g, split in enumerate(splits):
        print(
            f"fold {g + 1}/{len(splits)}: {len(split.test)} test clip(s), "
            f"{prior_config(cfg)['name'] if prior_config(cfg) else 'no'} prior on "
            f"{len(split.train)} training clips",
            flush=True,
        )
        prior, _, info = fit_or_load(
            prior_config(cfg),
            split.train,
            load,
            data_config(cfg),
            cache / "priors",
            featurizer=feat,
            progress=cfg.eval.progress,
        )
        priors.append(prior)
        folds_info.append({"fold": split.fold, "test": [c.key for c in split.test], **info})
        for ref in load(split.test):
            if cfg.eval.max_test_seconds:
                ref = ref.slice(0, int(round(cfg.eval.max_test_seconds * ref.fps)))
            pos, rot = synthesize_markers(ref, markerset)
            pos, rot = corrupt_markers(
                pos,
                rot if cfg.eval.orientations else None,
                noise_cm=cfg.eval.noise_cm,
                noise_deg=cfg.eval.noise_deg,
                dropout=cfg.eval.dropout,
                burst_frames=cfg.eval.burst_frames,
                rng=rng,
            )
            body = None
            if cfg.eval.skeleton == "template":
                body, _ = template_skeleton(pos, markerset)
            elif cfg.eval.skeleton == "calibrated":  # evaluation.calibrated: its own inputs
                args = (cfg, ref, markerset, feat, prior, split, load, rng, out)
                pos, rot, body = calibrated_item(*args)
            items.append(TestItem(g, ref, pos, rot, body))
    reconstructor = Reconstructor(
        feat,
        None if priors[0] is None else priors,
        markerset,
        items[-1].reference.skeleton,
        recon_cfg,
    )
    # the same 21 joints in every job; "free": those no marker sits on
    joints = list(range(1, len(canonical.JOINTS)))
    pinned = {canonical.JOINTS.index(m.joint) for m in markerset.markers}
    free = [j for j in joints if j not in pinned]
    module = ReconstructionEvaluator(
        reconstructor,
        list(canonical.JOINTS),
        joints,
        hparams,
        cfg.eval.figures,
        cfg.eval.video,
        free_joints=free,
    )
    loader = DataLoader(
        TestSequences(items),
        batch_sampler=LengthBatches(items, cfg.eval.batch_size),
        collate_fn=collate,
    )
    logger = TensorBoardLogger(str(out), name="tb", version="", default_hp_metric=False)
    trainer = L.Trainer(
        accelerator="cpu" if recon_cfg.device == "cpu" else "auto",
        devices=1,
        logger=logger,
        inference_mode=False,  # MAP reconstruction needs autograd inside the test loop
        enable_checkpointing=False,
        enable_model_summary=False,
        enable_progress_bar=cfg.eval.progress,
    )
    trainer.test(module, dataloaders=loader, verbose=False)
    s = module.summary
    s.update(
        job={k: v for k, v in hparams.items()},
        folds=folds_info,
        wall_seconds=time.perf_counter() - t_start,
        provenance=prov,
    )
    _write_csvs(out, s)
    if cfg.eval.save_bvh:
        _save_bvhs(out / "bvh", module)
    atomic_write(done, json.dumps(s, indent=1))
    return s


def _write_csvs(out: Path, s: dict) -> None:
    with open(out / "per_joint.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["joint", "err_deg", "err_cm"])
        for j, v in s["per_joint_deg"].items():
            w.writerow([j, f"{v:.4f}", f"{s['per_joint_cm'][j]:.4f}"])
    with open(out / "per_clip.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["clip", "err_deg"])
        for c, v in s["per_clip_deg"].items():
            w.writerow([c, f"{v:.4f}"])


def _save_bvhs(folder: Path, module: ReconstructionEvaluator) -> None:
    folder.mkdir(exist_ok=True)
    for item, local, root in module.results:
        ref = item.reference
        name = ref.name.replace("/", "__")
        save_bvh(Motion(name, ref.fps, item.body, root, local), folder / f"{name}.bvh")
