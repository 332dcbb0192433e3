"""`reconstruct(cfg)`: full-body motion from a few markers, MAP under a motion prior.

The work of `motionprior-reconstruct` (conf/reconstruct.yaml; see motionprior.cli.reconstruct
for the options), without Hydra's entry point (for tests and notebooks). The input is read
and checked first (motionprior.inputs), then the prior is loaded (`prior_file=`, with the
`featurizer.json` motionprior-fit writes beside it) or fitted on a catalog selection minus the
input's takes and cached (motionprior.evaluation.prior_cache), a physical marker set is
calibrated, and the take is solved frame by frame as a stream would be.

Writes, in `out`: `reconstruction.bvh` (canonical body), `reconstruction_native.bvh` (the input
motion's own rig), `metrics.json` (with a reference) and `reconstruction.gif` (`video=true`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tqdm.auto import tqdm

from motionprior.config import check_reconstruct_config, checked
from motionprior.data import canonical
from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog, Clip
from motionprior.data.files import atomic_write
from motionprior.data.io import save_bvh
from motionprior.data.io.recording import Recording
from motionprior.data.motion import Motion
from motionprior.data.retarget import from_canonical
from motionprior.data.skeleton import Skeleton
from motionprior.errors import ConfigError, InputError, existing_file
from motionprior.evaluation.metrics import sequence_errors, summarize
from motionprior.evaluation.prior_cache import fit_or_load, window_options
from motionprior.evaluation.protocol import database_clips
from motionprior.features import PoseFeaturizer
from motionprior.inputs import (
    Prepared,
    in_world_frame,
    load_recording,
    prepare_input,
    read_catalog,
)
from motionprior.priors import MixturePrior, load_prior
from motionprior.recon.calibration import calibrate
from motionprior.recon.markers import Markerset, load_markerset, markerset_from_dict
from motionprior.recon.physical_markers import (
    PhysicalMarkerset,
    is_physical,
    physical_markerset_from_dict,
)
from motionprior.recon.reconstructor import ReconConfig, Reconstructor
from motionprior.recon.stream import StreamingReconstructor, latency_summary
from motionprior.viz import render


def saved_prior_meta(path: Path, what: str = "prior_file") -> dict:
    """featurizer.json beside a saved prior: featurizer state, window, data (fps), clips."""
    meta_path = path.parent / "featurizer.json"
    if not meta_path.is_file():
        raise InputError(
            f"{what} {path}: no featurizer.json beside it (motionprior-fit writes both)"
        )
    try:
        meta = json.loads(meta_path.read_text())
        meta["featurizer"]["moving"]
    except (ValueError, KeyError, TypeError) as e:
        raise InputError(f"{meta_path}: not a motionprior-fit featurizer.json ({e})") from None
    return meta


def load_saved_prior(
    path: str | os.PathLike, meta: dict | None = None, what: str = "prior_file"
) -> tuple[MixturePrior, PoseFeaturizer, int, float | None]:
    """(prior, featurizer, window, fps) of a saved prior (prior.pt + featurizer.json); errors
    name the option `what` the path came from."""

    path = existing_file(what, path, option=False, error=InputError)
    meta = meta or saved_prior_meta(path, what)
    try:
        prior = load_prior(path)
    except Exception as e:  # torch.load raises many kinds on a file that is not a prior
        raise InputError(f"{what} {path}: cannot load ({e})") from None
    feat = PoseFeaturizer.from_state_dict(meta["featurizer"])
    window = int(meta.get("window", 1))
    fps = (meta.get("data") or {}).get("fps")
    return prior, feat, window, (float(fps) if fps else None)


def training_clips(cfg: DictConfig, catalog: Catalog, held_out: set[str]) -> list[Clip]:
    """The clips a catalog prior is fitted on: the database (evaluation.protocol) minus the
    held-out clips' takes, `train.*` applied."""
    try:
        pool = database_clips(catalog, cfg.data.category, cfg.data.db)
    except ValueError as e:
        raise InputError(str(e)) from None
    # a held-out clip's whole take goes (the same CMU trial may stand in two files)
    exclude = catalog.with_takes(set(held_out) | {str(k) for k in cfg.train.exclude})
    sel = Catalog(catalog.root, pool).select(
        skeleton=cfg.train.skeleton or None,
        exclude=exclude,
        limit=int(cfg.train.limit) if cfg.train.limit else None,
    )
    if not sel.clips:
        raise InputError(
            f"no training clips: category {cfg.data.category!r} (db={cfg.data.db}), "
            f"rig {cfg.train.skeleton!r}, after holding out {sorted(exclude)}"
        )
    return sel.clips


# -- the solve -----------------------------------------------------------------------------


def reconstruct_frames(
    reconstructor: Reconstructor,
    skeleton: Skeleton,
    positions: np.ndarray,
    rotations: np.ndarray | None,
    progress: bool = True,
    stats: dict | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stream (T, M, 3) positions [and (T, M, 3, 3) rotations] through the solver, frame by
    frame: local rotations (T, J, 3, 3), root (T, 3), iterations (T,), latency (T,) seconds;
    `stats` (a dict) gets the stream's summary (lost and recovered frames)."""

    stream = StreamingReconstructor(reconstructor, skeleton)
    T = positions.shape[0]
    J = skeleton.num_joints
    local, root = np.empty((T, J, 3, 3)), np.empty((T, 3))
    iters, latency = np.zeros(T, dtype=np.int64), np.zeros(T)
    for t in tqdm(range(T), desc="reconstructing", unit="frame", disable=not progress):
        f = stream.step(positions[t], None if rotations is None else rotations[t])
        local[t], root[t], iters[t], latency[t] = (
            f.local_rotations,
            f.root_position,
            f.n_iter,
            f.latency_s,
        )
    if stats is not None:
        stats.update(stream.summary())
    return local, root, iters, latency


def calibrate_physical(
    cfg: DictConfig,
    prep: Prepared,
    physical: PhysicalMarkerset,
    feat: PoseFeaturizer,
    prior: MixturePrior | None,
    recon: dict,
) -> Markerset:
    """Calibrate the subject on the first `calibration_frames` frames (bone lengths unless
    skeleton= gave them, and the marker offsets), set prep.skeleton, and return the markerset
    the take is solved with: the labels with their calibrated offsets, or (virtual=) the
    virtual set derived from the clusters, prep's markers replaced by it."""

    offsets = None
    n = int(cfg.calibration_frames or 0)
    if n > 0:
        try:
            cal = calibrate(
                prep.positions[:n],
                physical,
                feat,
                prior,
                prep.skeleton,
                ReconConfig(**recon),
                rounds=int(cfg.calibration_rounds),
                fit_bones=not prep.body_given,
                prior_weight=float(cfg.calibration_prior_weight),
            )
        except ValueError as e:
            raise InputError(f"calibration: {e}") from None
        prep.skeleton, offsets = cal.skeleton, cal.offsets
        scales = ", ".join(f"{k} {v:.3f}" for k, v in cal.scales.items())
        print(
            f"calibrated on {cal.frames} frames: marker residual {cal.rms_mm[0]:.1f} -> "
            f"{cal.rms_mm[-1]:.1f} mm RMS; "
            + ("bone lengths vs the scaled template: " + scales if not prep.body_given else "")
        )
    if not cfg.virtual:
        return physical.as_markerset(offsets)
    T = prep.positions.shape[0]
    rec = Recording(prep.positions, None, physical.labels, prep.fps)
    try:
        virt = physical.virtual_recording(rec, str(cfg.virtual), offsets)
    except (KeyError, ValueError) as e:
        raise InputError(f"virtual: {e.args[0] if e.args else e}") from None
    prep.positions = virt.positions
    prep.rotations = virt.rotations if cfg.orientations else None
    assert prep.positions.shape[0] == T
    return load_markerset(str(cfg.virtual))


def reconstruct(cfg: DictConfig) -> dict:
    """Reconstruct the input of `cfg` (conf/reconstruct.yaml); returns what was written.

    Raises InputError for bad inputs (main() prints it in one line and exits non-zero).
    """
    # fail fast, before any prior is fitted: bad values, files that are not there, a malformed
    # recording
    try:
        checked(check_reconstruct_config, cfg)
    except ConfigError as e:  # reconstruct() raises InputError for every bad input
        raise InputError(str(e)) from None
    recording = None
    if cfg.markers and not cfg.input:
        up = cfg.markers_up if in_world_frame(cfg.markers) else None
        recording = load_recording(cfg.markers, cfg.markers_units, up)
    if cfg.threads:
        torch.set_num_threads(int(cfg.threads))

    physical = None
    try:
        ms_cfg = OmegaConf.to_container(cfg.markerset, resolve=True)
        if is_physical(ms_cfg):
            physical = physical_markerset_from_dict(ms_cfg)
            markerset = physical.as_markerset()
        else:
            markerset = markerset_from_dict(ms_cfg)
    except (KeyError, ValueError, TypeError) as e:
        raise InputError(f"markerset: {e}") from None
    if cfg.virtual and physical is None:
        raise InputError(f"virtual={cfg.virtual} needs a physical markerset (e.g. cmu41)")
    recon = OmegaConf.to_container(cfg.recon, resolve=True)

    # 1. what the prior needs to know first (its frame rate), then the input, checked early
    meta = None
    if cfg.prior_file:
        prior_path = existing_file("prior_file", cfg.prior_file, option=False, error=InputError)
        meta = saved_prior_meta(prior_path)
        prior_fps = float((meta.get("data") or {}).get("fps") or cfg.data.fps)
    else:
        prior_fps = float(cfg.data.fps)
    catalog = read_catalog(cfg, required=not cfg.prior_file)
    prep = prepare_input(cfg, markerset, prior_fps, catalog, recording, physical)
    if catalog is not None and prep.held_out:  # a held-out clip's twins (same take) go too
        prep.held_out = catalog.with_takes(prep.held_out)

    # 2. the prior
    if cfg.prior_file:
        prior, feat, window, _ = load_saved_prior(prior_path, meta)
        if window != recon["window"]:
            prep.notes.append(f"recon.window set to the prior's window {window}")
            recon["window"] = window
        trained = set(meta.get("clips") or [])
        if prep.held_out & trained:
            prep.notes.append(
                f"the prior was trained on {sorted(prep.held_out & trained)}: "
                "errors are optimistic (not a held-out clip)"
            )
        prior_info = {"prior_file": str(prior_path), "prior": meta.get("prior")}
    else:
        clips = training_clips(cfg, catalog, prep.held_out)
        prior_cfg = OmegaConf.to_container(cfg.prior, resolve=True)
        prior_cfg = None if prior_cfg["name"] == "none" else prior_cfg
        data_cfg = {
            "fps": cfg.data.fps,
            "window": recon["window"],
            "stride": cfg.data.train_stride,
            "max_windows": cfg.data.max_windows,
            "seed": cfg.seed,
            **window_options(cfg.data),
        }
        cache = Path(cfg.paths.cache)

        def load(cl):
            return load_canonical(catalog, cl, cfg.data.fps, cache / "motions", cfg.progress)

        name = prior_cfg["name"] if prior_cfg else "no"
        print(f"{name} prior on {len(clips)} clips ({cfg.data.category}, db={cfg.data.db})")
        try:
            prior, feat, info = fit_or_load(prior_cfg, clips, load, data_cfg, cache / "priors")
        except (FileNotFoundError, KeyError, ValueError) as e:
            raise InputError(f"fitting the prior: {e}") from None
        print(f"  {'loaded from cache' if info['cached'] else 'fitted'} ({info['key']})")
        prior_info = {
            "prior": prior_cfg,
            "train_clips": len(clips),
            "held_out": sorted(prep.held_out | {str(k) for k in cfg.train.exclude}),
            **{k: v for k, v in info.items() if k in ("key", "cached", "train_windows")},
        }
    if physical is not None:
        markerset = calibrate_physical(cfg, prep, physical, feat, prior, recon)
    try:
        rcfg = ReconConfig(**recon)
        reconstructor = Reconstructor(feat, prior, markerset, prep.skeleton, rcfg)
    except (TypeError, ValueError) as e:
        raise InputError(f"recon: {e}") from None
    for note in prep.notes:
        print(f"note: {note}")

    # 3. the solve, frame by frame
    T, M = prep.positions.shape[:2]
    missing = ~np.isfinite(prep.positions).all(-1)
    print(
        f"reconstructing {T} frames at {prep.fps:g} fps from {M} {markerset.name} markers "
        f"({'positions and orientations' if prep.rotations is not None else 'positions'}, "
        f"{100 * missing.mean():.1f}% missing), solver {rcfg.solver}"
    )
    health: dict = {}
    local, root, iters, latency = reconstruct_frames(
        reconstructor, prep.skeleton, prep.positions, prep.rotations, cfg.progress, health
    )

    # 4. outputs
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    result = Motion(prep.name, prep.fps, prep.skeleton, root, local)
    written = {"bvh": str(out / "reconstruction.bvh")}
    save_bvh(result, out / "reconstruction.bvh")
    if prep.source is not None:
        src = prep.source
        native = from_canonical(result, src.tpose, src.native.skeleton)
        save_bvh(native, out / "reconstruction_native.bvh")
        written["native_bvh"] = str(out / "reconstruction_native.bvh")
    solver_stats = {
        "solver": rcfg.solver,
        "iterations_per_frame": float(iters.mean()),
        "max_iterations": int(iters.max()),
        # latency of the warm frames: the first starts cold with its own budget
        **latency_summary(latency[1:] if T > 1 else latency, prep.fps),
        "lost_frames": health["lost_frames"],
        "recovered_frames": health["recovered_frames"],
    }
    summary: dict = {"outputs": written, "solver": solver_stats}
    if prep.reference is not None:
        # a physical set's body is calibrated: joint positions come from it
        errs = sequence_errors(
            prep.reference, local, root, prep.skeleton if physical is not None else None
        )
        metrics = summarize([errs], list(feat.moving), list(canonical.JOINTS))
        metrics.pop("per_clip_deg", None)
        metrics.update(
            input=str(cfg.input or cfg.markers),
            reference=prep.reference.name,
            markerset=markerset.name,
            fps=prep.fps,
            missing_fraction=float(missing.mean()),
            orientations=prep.rotations is not None,
            noise_cm=float(cfg.noise_cm),
            dropout=float(cfg.dropout),
            burst_frames=int(cfg.burst_frames),
            solver=solver_stats,
            **prior_info,
        )
        atomic_write(out / "metrics.json", json.dumps(metrics, indent=1))
        written["metrics"] = str(out / "metrics.json")
        summary["metrics"] = metrics
        print(
            f"error: {metrics['err_deg']:.2f} deg per moving joint, {metrics['err_cm']:.2f} cm "
            f"per joint, root {metrics['root_cm']:.2f} cm"
        )
    if cfg.video:
        pos_cm = None if prep.reference is None else errs.pos_cm
        written["video"] = str(_video(cfg, out, prep, result, missing, pos_cm))
    print(
        f"solver: {solver_stats['iterations_per_frame']:.1f} iterations/frame, latency median "
        f"{solver_stats['median_ms']:.1f} ms, p95 {solver_stats['p95_ms']:.1f} ms "
        f"(frame interval {solver_stats['budget_ms']:.1f} ms); {health['lost_frames']} frames "
        f"lost, {health['recovered_frames']} recovered"
    )
    for path in written.values():
        print(f"wrote {path}")
    return summary


def _video(
    cfg: DictConfig,
    out: Path,
    prep: Prepared,
    result: Motion,
    missing: np.ndarray,
    pos_cm: np.ndarray | None,
) -> Path:
    """reconstruction.gif: reference vs reconstruction (joints coloured by their (T, J) error
    `pos_cm`), or the reconstruction with the markers it was given (NaN where missing)."""

    path = out / "reconstruction.gif"
    secs = float(cfg.video_seconds) if cfg.video_seconds else None
    markers = np.where(missing[..., None], np.nan, prep.positions)
    if prep.reference is not None:
        render(
            [prep.reference, result],
            path,
            labels=["reference", "reconstruction"],
            errors=pos_cm,
            markers=markers,
            max_seconds=secs,
        )
    else:
        render([result], path, labels=["reconstruction"], markers=markers, max_seconds=secs)
    return path
