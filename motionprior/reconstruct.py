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
import sys
import types
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from motionprior.config import check_reconstruct_config, checked
from motionprior.data import canonical
from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog, Clip
from motionprior.data.files import atomic_write
from motionprior.data.io import save_bvh
from motionprior.data.io.recording import Recording
from motionprior.data.motion import Motion
from motionprior.data.retarget import from_canonical
from motionprior.errors import ConfigError, InputError, existing_file
from motionprior.evaluation.metrics import sequence_errors, summarize
from motionprior.evaluation.prior_cache import fit_or_load, window_options
from motionprior.evaluation.protocol import database_clips
from motionprior.features import PoseFeaturizer
from motionprior.inputs import (
    Prepared,
    held_out_keys,
    in_world_frame,
    load_recording,
    prepare_input,
    read_catalog,
)
from motionprior.priors import MixturePrior, load_prior
from motionprior.priors.bundle import read_meta
from motionprior.recon.calibration import CONVERGED_MM, calibrate
from motionprior.recon.markers import Markerset, load_markerset, markerset_from_dict
from motionprior.recon.physical_markers import (
    PhysicalMarkerset,
    is_physical,
    physical_markerset_from_dict,
)
from motionprior.recon.reconstructor import ReconConfig, Reconstructor
from motionprior.recon.stream import latency_summary, reconstruct_frames
from motionprior.viz import render


def saved_prior_meta(path: Path, what: str = "prior_file") -> dict:
    """What a saved prior says of itself (priors.bundle.read_meta: inside prior.pt, or an older
    file's featurizer.json beside it): featurizer state, window, data (fps), clips."""
    try:
        return read_meta(path)
    except ValueError as e:
        raise InputError(f"{what} {' '.join(str(e).split())}") from None
    except Exception as e:  # torch.load raises many kinds on a file that is not a prior
        first = (str(e).splitlines() or [type(e).__name__])[0]
        raise InputError(
            f"{what} {path}: not a prior file of motionprior-fit (prior.pt, featurizer.json "
            f"beside older ones): {first}"
        ) from None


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
    exclude = catalog.with_takes(held_out) | held_out_keys(
        catalog, cfg.train.exclude, "train.exclude"
    )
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
        if not cal.converged:  # placements unlike the set's: say so, do not reconstruct
            raise InputError(
                f"calibration did not converge: marker residual {cal.rms_mm[0]:.1f} -> "
                f"{cal.rms_mm[-1]:.1f} mm RMS (> {CONVERGED_MM:g} mm; the labels' attachments "
                f"differ from markerset {physical.name}'s, or labels are swapped)"
            )
        prep.skeleton, offsets = cal.skeleton, cal.offsets
        prep.calibration = cal.as_dict(physical.labels)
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


@dataclass
class Solved:
    """A solved take: the motion on the canonical body and how the solver did.

    motion: (T, J, 3, 3) local rotations and (T, 3) root on prep.skeleton; iters (T,) and
    latency (T,) seconds per frame; missing (T, M) the marker samples absent."""

    motion: Motion
    markerset: Markerset
    solver: str
    iters: np.ndarray
    latency: np.ndarray
    missing: np.ndarray
    health: dict  # the stream's summary: lost_frames, recovered_frames


def reconstruct(cfg: DictConfig) -> dict:
    """Reconstruct the input of `cfg` (conf/reconstruct.yaml) and write it into `cfg.out`;
    returns what was written (and the metrics, with a reference).

    The steps (each a function below): read the input, get the prior, solve, write. Raises
    InputError for bad inputs (main() prints it in one line and exits non-zero).
    """
    prep, markerset, physical, catalog, meta = read_input(cfg)
    prior, feat, recon, prior_info = get_prior(cfg, prep, catalog, meta)
    solved = solve(cfg, prep, markerset, physical, prior, feat, recon)
    return write_outputs(cfg, prep, solved, physical, feat, prior_info)


def markerset_of(cfg: DictConfig) -> tuple[Markerset, PhysicalMarkerset | None]:
    """The markerset of `cfg.markerset` (a physical set as its labels) and the physical set."""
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
    return markerset, physical


def read_input(cfg: DictConfig, recording: Recording | None = None):
    """Step 1: check the options, read the input (a motion file or a recording; `recording`:
    one already in memory, for markers=), before any prior is fitted.

    Returns (Prepared, markerset, physical set or None, catalog or None, the saved prior's
    meta or None)."""
    # fail fast, before any prior is fitted: bad values, files that are not there, a malformed
    # recording
    in_memory = recording is not None
    try:
        checked(lambda c: check_reconstruct_config(c, in_memory), cfg)
    except ConfigError as e:  # reconstruct() raises InputError for every bad input
        raise InputError(str(e)) from None
    if recording is None and cfg.markers and not cfg.input:
        up = cfg.markers_up if in_world_frame(cfg.markers) else None
        recording = load_recording(cfg.markers, cfg.markers_units, up)
    if cfg.threads:
        torch.set_num_threads(int(cfg.threads))
    markerset, physical = markerset_of(cfg)
    # what the prior needs to know first (its frame rate), then the input, checked early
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
    return prep, markerset, physical, catalog, meta


def get_prior(cfg: DictConfig, prep: Prepared, catalog: Catalog | None, meta: dict | None):
    """Step 2: the saved prior (`prior_file=`), or one fitted on the catalog minus the input's
    takes and cached. Returns (prior or None, featurizer, recon options, what to report)."""
    recon = OmegaConf.to_container(cfg.recon, resolve=True)
    if cfg.prior_file:
        prior, feat, window, _ = load_saved_prior(cfg.prior_file, meta)
        if not feat.is_canonical:  # a file of an older motionprior-fit (a fitted layout)
            prep.notes.append(
                f"the prior's pose layout has {len(feat.moving)} of the 21 canonical joints "
                "(an older motionprior-fit): the others are held at its fixed rotations; "
                "refit it for the one layout"
            )
        if window != recon["window"]:
            prep.notes.append(f"recon.window set to the prior's window {window}")
            recon["window"] = window
        trained = set(meta.get("clips") or [])
        if prep.held_out & trained:
            prep.notes.append(
                f"the prior was trained on {sorted(prep.held_out & trained)}: "
                "errors are optimistic (not a held-out clip)"
            )
        info = {"prior_file": str(Path(cfg.prior_file).expanduser()), "prior": meta.get("prior")}
        return prior, feat, recon, info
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
        prior, feat, fitted = fit_or_load(prior_cfg, clips, load, data_cfg, cache / "priors")
    except (FileNotFoundError, KeyError, ValueError) as e:
        raise InputError(f"fitting the prior: {e}") from None
    print(f"  {'loaded from cache' if fitted['cached'] else 'fitted'} ({fitted['key']})")
    info = {
        "prior": prior_cfg,
        "train_clips": len(clips),
        "held_out": sorted(prep.held_out | held_out_keys(catalog, cfg.train.exclude)),
        **{k: v for k, v in fitted.items() if k in ("key", "cached", "train_windows")},
    }
    return prior, feat, recon, info


def solve(
    cfg: DictConfig,
    prep: Prepared,
    markerset: Markerset,
    physical: PhysicalMarkerset | None,
    prior: MixturePrior | None,
    feat: PoseFeaturizer,
    recon: dict,
) -> Solved:
    """Step 3: calibrate a physical set's subject, then solve the take frame by frame."""
    if physical is not None:
        markerset = calibrate_physical(cfg, prep, physical, feat, prior, recon)
    try:
        rcfg = ReconConfig(**recon)
        reconstructor = Reconstructor(feat, prior, markerset, prep.skeleton, rcfg)
    except (TypeError, ValueError) as e:
        raise InputError(f"recon: {e}") from None
    for note in prep.notes:
        print(f"note: {note}")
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
    motion = Motion(prep.name, prep.fps, prep.skeleton, root, local)
    return Solved(motion, markerset, rcfg.solver, iters, latency, missing, health)


def solver_summary(solved: Solved) -> dict:
    """Iterations and latency of the warm frames (the first starts cold with its own budget)."""
    T, lat = len(solved.latency), solved.latency
    return {
        "solver": solved.solver,
        "iterations_per_frame": float(solved.iters.mean()),
        "max_iterations": int(solved.iters.max()),
        **latency_summary(lat[1:] if T > 1 else lat, solved.motion.fps),
        "lost_frames": solved.health["lost_frames"],
        "recovered_frames": solved.health["recovered_frames"],
    }


def write_outputs(
    cfg: DictConfig,
    prep: Prepared,
    solved: Solved,
    physical: PhysicalMarkerset | None,
    feat: PoseFeaturizer,
    prior_info: dict,
) -> dict:
    """Step 4: the BVH files, the metrics against a reference, the video, into `cfg.out`."""
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    result, missing = solved.motion, solved.missing
    written = {"bvh": str(out / "reconstruction.bvh")}
    save_bvh(result, out / "reconstruction.bvh")
    if prep.calibration is not None:
        atomic_write(out / "calibration.json", json.dumps(prep.calibration, indent=1))
        written["calibration"] = str(out / "calibration.json")
    if prep.source is not None:
        src = prep.source
        native = from_canonical(result, src.tpose, src.native.skeleton)
        src.save_native(native, out / "reconstruction_native.bvh")  # in the input's units
        written["native_bvh"] = str(out / "reconstruction_native.bvh")
    solver_stats = solver_summary(solved)
    summary: dict = {"outputs": written, "solver": solver_stats}
    if prep.reference is not None:
        # a physical set's body is calibrated: joint positions come from it
        errs = sequence_errors(
            prep.reference,
            result.local_rotations,
            result.root_positions,
            prep.skeleton if physical is not None else None,
        )
        # the evaluation's metric: every non-root canonical joint, whatever the prior's layout
        metrics = summarize([errs], list(range(1, len(canonical.JOINTS))), list(canonical.JOINTS))
        metrics.pop("per_clip_deg", None)
        metrics.update(
            input=str(cfg.input or cfg.markers),
            reference=prep.reference.name,
            markerset=solved.markerset.name,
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
            f"error: {metrics['err_deg']:.2f} deg per joint (21 canonical joints), "
            f"{metrics['err_cm']:.2f} cm "
            f"per joint, root {metrics['root_cm']:.2f} cm"
        )
    if cfg.video:
        pos_cm = None if prep.reference is None else errs.pos_cm
        written["video"] = str(_video(cfg, out, prep, result, missing, pos_cm))
    print(
        f"solver: {solver_stats['iterations_per_frame']:.1f} iterations/frame, latency median "
        f"{solver_stats['median_ms']:.1f} ms, p95 {solver_stats['p95_ms']:.1f} ms "
        f"(frame interval {solver_stats['budget_ms']:.1f} ms); "
        f"{solver_stats['lost_frames']} frames lost, {solver_stats['recovered_frames']} recovered"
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


class _CallableModule(types.ModuleType):
    """`motionprior.reconstruct` is this module once it is imported (the package attribute
    the import system sets) and the one-call API (motionprior.api.reconstruct) before: calling
    the module calls the API, so `motionprior.reconstruct(markers, prior=...)` is the same
    call either way."""

    def __call__(self, *args, **kwargs):
        from motionprior.api import reconstruct as api_reconstruct

        return api_reconstruct(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
