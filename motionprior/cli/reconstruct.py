"""`motionprior-reconstruct`: full-body motion from a few markers, MAP under a motion prior.

    motionprior-reconstruct input=clip.bvh prior=fa data=walking
    motionprior-reconstruct input=clip.amc dropout=0.2 burst_frames=12 noise_cm=0.5 video=true
    motionprior-reconstruct markers=take.csv prior_file=runs/priors/fa-walking-self/prior.pt \
        skeleton=subject.bvh
    motionprior-reconstruct markers=take.npz reference=take.bvh markerset=full18

Input: a motion file (`input=`: retargeted to the canonical body, its markers synthesised with
the markerset, optionally corrupted, and the result scored against it), or a marker recording
(`markers=`, see `motionprior.data.io.recording`; its marker names must be the markerset's), scored
when `reference=` gives the take as a motion file. The subject's bone lengths come from
`skeleton=`, else the input's or reference's body, else a template body scaled to the markers.

Prior: a saved one (`prior_file=`, with `featurizer.json` beside it, as motionprior-fit
writes), or fitted on a catalog selection (`prior=... data=...`, `train.*`) and cached under
`paths.cache`. A catalog clip given as input or reference is held out of the training clips.

Output, in `out`: `reconstruction.bvh` (canonical body), `reconstruction_native.bvh` (the input
motion's own rig), `metrics.json` (with a reference) and `reconstruction.gif` (`video=true`).
Bad inputs end with one line on stderr and a non-zero exit status, the options checked before
anything is read (motionprior.cli.validate), and a failed run leaves no directory behind.
`run(cfg)` does the work without Hydra's entry point (for tests and notebooks).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf

from motionprior.cli.validate import (
    ConfigError,
    check_reconstruct_config,
    checked,
    guard,
    hydra_run_dir,
)
from motionprior.data.paths import config_dir

if TYPE_CHECKING:
    from motionprior.data.catalog import Catalog, Clip
    from motionprior.data.io.recording import Recording
    from motionprior.data.motion import Motion
    from motionprior.data.retarget import TPose
    from motionprior.data.skeleton import Skeleton
    from motionprior.features import PoseFeaturizer
    from motionprior.priors import MixturePrior
    from motionprior.recon.markers import Markerset
    from motionprior.recon.physical_markers import PhysicalMarkerset
    from motionprior.recon.reconstructor import Reconstructor

PROG = "motionprior-reconstruct"

_Z_UP_TO_Y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


class InputError(ConfigError):
    """A bad input (file, recording, option): reported in one line, no traceback."""


@dataclass
class LoadedMotion:
    """A motion file on its own rig and on the canonical body."""

    native: Motion  # on the native skeleton (T-pose frame dropped, resampled)
    canonical: Motion  # on the canonical body
    tpose: TPose  # the native skeleton's T-pose (for from_canonical)
    key: str | None  # its catalog key, when the file is a catalog clip


@dataclass
class Prepared:
    """Everything the solve needs about the input."""

    name: str
    fps: float
    positions: np.ndarray  # (T, M, 3) metres, NaN where missing
    rotations: np.ndarray | None  # (T, M, 3, 3) or None
    skeleton: Skeleton | None  # the subject's canonical body
    reference: Motion | None = None  # canonical motion to score against
    source: LoadedMotion | None = None  # the input= motion (for the native BVH)
    held_out: set[str] = field(default_factory=set)
    notes: list[str] = field(default_factory=list)
    body_given: bool = False  # the skeleton came from skeleton= (calibrate offsets only)


# -- inputs --------------------------------------------------------------------------------


def _existing(path: str, what: str) -> Path:
    p = Path(os.path.expanduser(str(path)))
    if not p.exists():
        raise InputError(f"{what} {p}: no such file")
    if not p.is_file():
        raise InputError(f"{what} {p}: not a file")
    return p


def _read_catalog(cfg: DictConfig, required: bool) -> Catalog | None:
    from motionprior.data.catalog import Catalog

    try:
        return Catalog.read(cfg.data.root, cfg.data.catalog)
    except (FileNotFoundError, ValueError) as e:
        if required:
            raise InputError(str(e)) from None
        return None


def _clip_of(catalog: Catalog | None, path: Path) -> Clip | None:
    """The catalog clip stored at `path`, or None."""
    if catalog is None:
        return None
    try:
        rel = path.resolve().relative_to(catalog.root.resolve()).as_posix()
    except ValueError:
        return None
    return next((c for c in catalog.clips if c.path == rel), None)


def load_motion_file(
    path: str | os.PathLike,
    what: str = "motion",
    *,
    asf: str | os.PathLike | None = None,
    rig: str | None = None,
    catalog: Catalog | None = None,
    fps: float | None = None,
) -> LoadedMotion:
    """Read a .bvh/.amc as the catalog reads its clips: in its rig's units, a T-pose first
    frame dropped, resampled to `fps` (None: the file's), retargeted to the canonical body.

    rig: a rig label (default: the catalog row's when the file is a catalog clip, else
    detected from the joint names). asf: the .asf of an .amc (default: the catalog's, or the
    one beside it). Every failure is an InputError naming `what` and the file.
    """
    from motionprior.data.catalog import has_tpose_first_frame
    from motionprior.data.io import MotionFormatError, load_motion
    from motionprior.data.retarget import build_tpose, to_canonical
    from motionprior.data.rigs import detect_rig, load_rig

    path = _existing(str(path), what)
    clip = _clip_of(catalog, path)
    if asf is None and clip is not None and clip.asf:
        asf = catalog.root / clip.asf
    if asf is not None:
        asf = _existing(str(asf), "asf")
    try:
        if rig:
            the_rig = load_rig(rig)
        elif clip is not None:
            the_rig = load_rig(clip.skeleton)
        else:
            the_rig = detect_rig(load_motion(path, asf=asf).skeleton)
        units = "auto" if the_rig.units in ("asf", "auto") else the_rig.units
        native = load_motion(path, asf=asf, units=units)
        if has_tpose_first_frame(native):  # a calibration pose glued on, as the catalog drops
            native = native.slice(1)
        if fps is not None:
            native = native.resample(fps)
        native.name = clip.key if clip is not None else path.stem
        tpose = build_tpose(the_rig, native.skeleton)
        canonical = to_canonical(native, tpose=tpose)
    except MotionFormatError as e:
        raise InputError(str(e)) from None
    except (KeyError, ValueError) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else str(e)
        raise InputError(f"{what} {path}: {msg}") from None
    return LoadedMotion(native, canonical, tpose, clip.key if clip is not None else None)


def load_recording(
    path: str | os.PathLike, units: str | None = None, up: str | None = None
) -> Recording:
    """A marker recording of any type (.csv, .npz, .c3d, .trc: `io.marker_files`), its errors
    as InputError. units / up: how to read a C3D/TRC that does not say (None: its format's
    default)."""
    from motionprior.data.io.marker_files import read_marker_file

    path = _existing(str(path), "markers")
    try:
        return read_marker_file(path, units=units, up=up)
    except (ValueError, OSError) as e:
        raise InputError(str(e)) from None


def _in_world_frame(path: str | os.PathLike) -> bool:
    """Whether the reader of this file already turned it into the canonical world (C3D, TRC)."""
    return Path(path).suffix.lower() in (".c3d", ".trc")


def _rotate_up(rec: Recording, up: str | None) -> Recording:
    """A .csv/.npz recording's world turned Y up (`up` y, z, or None for y)."""
    from motionprior.data.io.recording import Recording

    u = "y" if up is None else str(up).lower()
    if u == "z":
        w = _Z_UP_TO_Y
        rot = None if rec.rotations is None else w @ rec.rotations
        return Recording(rec.positions @ w.T, rot, rec.names, rec.fps)
    if u != "y":
        raise InputError(f"markers_up must be y or z, got {up!r}")
    return rec


def read_markers(
    path: str | os.PathLike, markerset: Markerset, up: str = "y", rec: Recording | None = None
) -> Recording:
    """The recording at `path` (or `rec`, already read from it) with its markers in the
    markerset's order (the same set of names required), in metres, Y up (`up="z"`: the
    recording's world is Z up and is rotated)."""
    path = Path(path)
    rec = rec if rec is not None else load_recording(path)
    want, have = markerset.names, rec.names
    if set(want) != set(have):
        missing = [n for n in want if n not in have]
        extra = [n for n in have if n not in want]
        what = [f"lacks {missing}"] if missing else []
        what += [f"has {extra}, not in the markerset"] if extra else []
        raise InputError(
            f"{path}: its markers do not match markerset {markerset.name}: it "
            + " and ".join(what)
            + f" ({_markerset_hint(have)})"
        )
    rec = rec.select(want)
    return rec if _in_world_frame(path) else _rotate_up(rec, up)


def _markerset_hint(names: list[str]) -> str:
    """Which markerset of conf/markerset/ has exactly these marker names, as advice."""
    from motionprior.recon.markers import load_markerset

    for path in sorted((config_dir() / "markerset").glob("*.yaml")):
        try:
            if set(load_markerset(path.stem).names) == set(names):
                return f"markerset={path.stem} has exactly these markers"
        except (KeyError, ValueError, TypeError):
            continue
    return "choose the markerset with markerset=..., or rename the recording's markers"


def prepare_input(
    cfg: DictConfig,
    markerset: Markerset,
    prior_fps: float,
    catalog: Catalog | None,
    recording: Recording | None = None,
    physical: PhysicalMarkerset | None = None,
) -> Prepared:
    """Load and check the input (motion file, or the recording `markers=`, already read as
    `recording` if given) before any prior is fitted. With a physical marker set, `markerset`
    is its labels (`PhysicalMarkerset.as_markerset`): a recording is matched to its labels
    (others ignored with a note) and an input= motion gives skin markers (positions)."""
    from motionprior.evaluation.corruption import corrupt_markers
    from motionprior.recon.markers import synthesize_markers

    if bool(cfg.input) == bool(cfg.markers):
        raise InputError(
            "give exactly one input: input=<motion file .bvh|.amc> or markers=<recording .csv|.npz>"
        )
    for key in ("noise_cm", "noise_deg"):
        if not float(cfg[key]) >= 0:
            raise InputError(f"{key} must be >= 0, got {cfg[key]}")
    if not 0 <= float(cfg.dropout) < 1:
        raise InputError(f"dropout must be in [0, 1), got {cfg.dropout}")
    if cfg.max_seconds is not None and not float(cfg.max_seconds) > 0:
        raise InputError(f"max_seconds must be positive, got {cfg.max_seconds}")
    body = None
    if cfg.skeleton:
        body = load_motion_file(cfg.skeleton, "skeleton", rig=cfg.rig_label, catalog=catalog)
    if cfg.input:
        if cfg.reference:
            raise InputError("reference= goes with markers=; an input= motion is its own reference")
        fps = float(cfg.fps) if cfg.fps else prior_fps
        src = load_motion_file(
            cfg.input, "input", asf=cfg.asf, rig=cfg.rig_label, catalog=catalog, fps=fps
        )
        ref = src.canonical
        if cfg.max_seconds:
            n = max(1, int(round(float(cfg.max_seconds) * ref.fps)))
            src = LoadedMotion(src.native.slice(0, n), ref.slice(0, n), src.tpose, src.key)
            ref = src.canonical
        # the markers come from the input's own body; skeleton= (if given) is what the solve uses
        skeleton = body.canonical.skeleton if body is not None else ref.skeleton
        pos, rot = synthesize_markers(ref, markerset)
        pos, rot = corrupt_markers(
            pos,
            rot if cfg.orientations and physical is None else None,
            noise_cm=float(cfg.noise_cm),
            noise_deg=float(cfg.noise_deg),
            dropout=float(cfg.dropout),
            burst_frames=int(cfg.burst_frames),
            rng=np.random.default_rng(int(cfg.seed)),
        )
        prep = Prepared(ref.name, ref.fps, pos, rot, skeleton, ref, src)
        prep.body_given = True  # the input's own body (or skeleton=): offsets only
        if src.key:
            prep.held_out.add(src.key)
        return prep

    if physical is not None:
        rec = recording if recording is not None else load_recording(cfg.markers)
        try:
            rec, notes = physical.match(rec, str(cfg.markers))
        except ValueError as e:
            raise InputError(str(e)) from None
        rec = rec if _in_world_frame(cfg.markers) else _rotate_up(rec, cfg.markers_up)
    else:
        rec, notes = read_markers(cfg.markers, markerset, cfg.markers_up, recording), []
    pos, rot = rec.positions, rec.rotations if cfg.orientations and physical is None else None
    if cfg.max_seconds:
        n = max(1, int(round(float(cfg.max_seconds) * rec.fps)))
        pos, rot = pos[:n], None if rot is None else rot[:n]
    if cfg.dropout or cfg.noise_cm or cfg.noise_deg:
        pos, rot = corrupt_markers(
            pos,
            rot,
            noise_cm=float(cfg.noise_cm),
            noise_deg=float(cfg.noise_deg),
            dropout=float(cfg.dropout),
            burst_frames=int(cfg.burst_frames),
            rng=np.random.default_rng(int(cfg.seed)),
        )
    if not np.isfinite(pos).all(-1).any():
        raise InputError(f"{cfg.markers}: every marker sample is missing")
    prep = Prepared(Path(cfg.markers).stem, rec.fps, pos, rot, None, notes=list(notes))
    if abs(rec.fps - prior_fps) > 1e-6 * prior_fps:
        prep.notes.append(
            f"the recording is at {rec.fps:g} fps but the prior models {prior_fps:g} fps motion "
            "(its window spans a different time): resample the recording for best results"
        )
    if cfg.reference:
        ref_file = load_motion_file(
            cfg.reference, "reference", rig=cfg.rig_label, catalog=catalog, fps=rec.fps
        )
        ref = ref_file.canonical
        T = pos.shape[0]
        if ref.num_frames < T:
            raise InputError(
                f"reference {cfg.reference}: {ref.num_frames} frames at {rec.fps:g} fps, "
                f"fewer than the recording's {T}"
            )
        prep.reference = ref.slice(0, T)
        if ref_file.key:
            prep.held_out.add(ref_file.key)
    if body is not None:
        prep.skeleton = body.canonical.skeleton
        prep.body_given = True
    elif prep.reference is not None and physical is None:  # (a physical set calibrates it)
        prep.skeleton = prep.reference.skeleton
    else:
        from motionprior.data.template import template_skeleton

        prep.skeleton, scale = template_skeleton(pos, markerset)
        if physical is None or not cfg.calibration_frames:
            prep.notes.append(
                f"no skeleton= given: the template body scaled by {scale:.3f} to the markers "
                "(pass skeleton=<a motion file of the subject> for its own bone lengths)"
            )
    return prep


# -- the prior -----------------------------------------------------------------------------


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
    from motionprior.features import PoseFeaturizer
    from motionprior.priors import load_prior

    path = _existing(str(path), what)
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
    """The clips a catalog prior is fitted on: the selection minus held-out clips."""
    from motionprior.data.catalog import Catalog

    if cfg.data.db not in ("self", "whole"):
        raise InputError(f"data.db must be 'self' or 'whole', got {cfg.data.db!r}")
    pool = catalog if cfg.data.db == "whole" else catalog.select(category=cfg.data.category)
    # a held-out clip's whole take goes (the same CMU trial may stand in two files)
    exclude = catalog.with_takes(set(held_out) | {str(k) for k in cfg.train.exclude})
    sel = Catalog(catalog.root, pool.clips).select(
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
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stream (T, M, 3) positions [and (T, M, 3, 3) rotations] through the solver, frame by
    frame: local rotations (T, J, 3, 3), root (T, 3), iterations (T,), latency (T,) seconds."""
    from tqdm.auto import tqdm

    from motionprior.recon.stream import StreamingReconstructor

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
    from motionprior.data.io.recording import Recording
    from motionprior.recon.calibration import calibrate
    from motionprior.recon.markers import load_markerset
    from motionprior.recon.reconstructor import ReconConfig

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


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def run(cfg: DictConfig) -> dict:
    """Reconstruct the input of `cfg` (conf/reconstruct.yaml); returns what was written.

    Raises InputError for bad inputs (main() prints it in one line and exits non-zero).
    """
    # fail fast, before the heavy imports: bad values, files that are not there, a malformed
    # recording
    try:
        checked(check_reconstruct_config, cfg)
    except ConfigError as e:  # run() raises InputError for every bad input
        raise InputError(str(e)) from None
    recording = None
    if cfg.markers and not cfg.input:
        up = cfg.markers_up if _in_world_frame(cfg.markers) else None
        recording = load_recording(cfg.markers, cfg.markers_units, up)
    import torch

    from motionprior.data import canonical
    from motionprior.data.cache import load_canonical
    from motionprior.data.io import save_bvh
    from motionprior.data.motion import Motion
    from motionprior.evaluation.metrics import sequence_errors, summarize
    from motionprior.evaluation.prior_cache import fit_or_load, window_options
    from motionprior.recon.markers import markerset_from_dict
    from motionprior.recon.reconstructor import ReconConfig, Reconstructor
    from motionprior.recon.stream import latency_summary

    if cfg.threads:
        torch.set_num_threads(int(cfg.threads))
    from motionprior.recon.physical_markers import is_physical, physical_markerset_from_dict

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
        prior_path = _existing(cfg.prior_file, "prior_file")
        meta = saved_prior_meta(prior_path)
        prior_fps = float((meta.get("data") or {}).get("fps") or cfg.data.fps)
    else:
        prior_fps = float(cfg.data.fps)
    catalog = _read_catalog(cfg, required=not cfg.prior_file)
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
    local, root, iters, latency = reconstruct_frames(
        reconstructor, prep.skeleton, prep.positions, prep.rotations, cfg.progress
    )

    # 4. outputs
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    result = Motion(prep.name, prep.fps, prep.skeleton, root, local)
    written = {"bvh": str(out / "reconstruction.bvh")}
    save_bvh(result, out / "reconstruction.bvh")
    if prep.source is not None:
        from motionprior.data.retarget import from_canonical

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
        _atomic_write(out / "metrics.json", json.dumps(metrics, indent=1))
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
        f"(frame interval {solver_stats['budget_ms']:.1f} ms)"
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
    from motionprior.viz import render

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


@hydra.main(config_path=str(config_dir()), config_name="reconstruct", version_base="1.3")
def main(cfg: DictConfig) -> None:
    with guard(PROG, hydra_run_dir(), runs_root=cfg.paths.runs, results=("reconstruction.bvh",)):
        run(cfg)


if __name__ == "__main__":
    main()
