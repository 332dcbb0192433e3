"""A reconstruction's input, read and checked before any prior is fitted.

A motion file (`input=`: read as the catalog reads its clips, retargeted to the canonical
body, its markers synthesised with the markerset and optionally corrupted; it is its own
reference) or a marker recording (`markers=`: .csv/.npz/.c3d/.trc, `motionprior.data.io`),
its markers matched to the markerset by name and its world turned Y up, scored when
`reference=` gives the take as a motion file. Every failure is an InputError naming the
option or the file.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from motionprior.data.catalog import Catalog, Clip, has_tpose_first_frame
from motionprior.data.io import MotionFormatError, load_motion, save_bvh
from motionprior.data.io.marker_files import read_marker_file
from motionprior.data.io.recording import Recording
from motionprior.data.motion import Motion
from motionprior.data.paths import config_dir
from motionprior.data.retarget import TPose, build_tpose, rig_for, to_canonical
from motionprior.data.rigs import load_rig
from motionprior.data.skeleton import Skeleton
from motionprior.errors import InputError, existing_file
from motionprior.evaluation.corruption import corrupt_markers
from motionprior.recon.markers import Markerset, load_markerset, synthesize_markers
from motionprior.recon.physical_markers import PhysicalMarkerset
from motionprior.recon.template import template_skeleton

_Z_UP_TO_Y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
# standing heights (metres) a human body can have: outside, the file's units are wrong
PLAUSIBLE_HEIGHT = (0.5, 2.5)
MIN_CALIBRATION_FRAMES = 3  # calibrate() needs three frames' worth of marker samples


def body_height(skeleton: Skeleton) -> float:
    """Standing height (metres) of a canonical body in its T-pose: the head's top (its end
    site) above the lower of the feet (toe ends, else the ankles)."""
    pos = np.zeros((skeleton.num_joints, 3))
    for j, p in enumerate(skeleton.parents):
        pos[j] = skeleton.offsets[j] + (pos[p] if p >= 0 else 0.0)
    pts = [pos] + [pos[j] + e for j, e in skeleton.end_sites.items()]
    y = np.concatenate([np.atleast_2d(q) for q in pts])[:, 1]
    return float(y.max() - y.min())


def _check_plausible(motion: Motion, what: str, path: Path | str, hint: str = "") -> None:
    """InputError where `motion` (canonical) has no frames or a body no human has."""
    if motion.num_frames < 1:
        raise InputError(f"{what} {path}: no frames (after dropping a T-pose frame)")
    h = body_height(motion.skeleton)
    lo, hi = PLAUSIBLE_HEIGHT
    if not lo <= h <= hi:
        raise InputError(
            f"{what} {path}: its body is {h:.2f} m tall, outside {lo:g}-{hi:g} m: wrong length "
            f"units? {hint or 'its rig YAML (conf/rig/) sets units: m, cm, mm, inch or cmu'}"
        )


@dataclass
class LoadedMotion:
    """A motion file on its own rig and on the canonical body."""

    native: Motion  # on the native skeleton (T-pose frame dropped, resampled)
    canonical: Motion  # on the canonical body
    tpose: TPose  # the native skeleton's T-pose (for from_canonical)
    key: str | None  # its catalog key, when the file is a catalog clip
    units: str = "cm"  # the length unit to write it back in: what its rig reads it as

    def save_native(self, motion: Motion, path: str | os.PathLike) -> None:
        """Write `motion` (on the native skeleton) as a BVH in the input's own units, so that
        reading it back with the same rig gives the same positions in metres."""
        save_bvh(motion, path, units=self.units)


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
    calibration: dict | None = None  # the subject calibration's summary (calibration.json)


def read_catalog(cfg: DictConfig, required: bool) -> Catalog | None:

    try:
        return Catalog.read(cfg.data.root, cfg.data.catalog)
    except (FileNotFoundError, ValueError) as e:
        if required:
            raise InputError(str(e)) from None
        return None


def file_sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _clip_of(catalog: Catalog | None, path: Path) -> Clip | None:
    """The catalog clip stored at `path`, or whose content it is (the catalog's sha256: a
    copy of a catalog file elsewhere is still that clip), or None."""
    if catalog is None:
        return None
    try:
        rel = path.resolve().relative_to(catalog.root.resolve()).as_posix()
        if (clip := next((c for c in catalog.clips if c.path == rel), None)) is not None:
            return clip
    except ValueError:
        pass
    if not any(c.sha256 for c in catalog.clips):
        return None
    digest = file_sha256(path)
    return next((c for c in catalog.clips if c.sha256 == digest), None)


def held_out_keys(catalog: Catalog, items: str | Iterable[str], what: str = "exclude") -> set[str]:
    """The clip keys `items` hold out, whole takes: each item a take id (the catalog's `take`
    column), a clip key, a catalog path, or a motion file anywhere (matched by path or
    content); every clip of each named take is in the result. An item that names nothing in
    the catalog is an InputError naming `what`."""
    keys: set[str] = set()
    for item in [items] if isinstance(items, str) else [str(i) for i in items]:
        by_take = {c.key for c in catalog.clips if c.take_id == item}
        by_key = {c.key for c in catalog.clips if item in (c.key, c.path)}
        clip = None
        if not (by_take or by_key) and Path(item).is_file():
            clip = _clip_of(catalog, Path(item))
        found = by_take | by_key | ({clip.key} if clip is not None else set())
        if not found:
            raise InputError(
                f"{what}: {item!r} is no take, clip key or file of the catalog "
                f"{catalog.root / 'catalog.csv'}"
            )
        keys |= found
    return catalog.with_takes(keys)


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

    path = existing_file(what, path, option=False, error=InputError)
    clip = _clip_of(catalog, path)
    if asf is None and clip is not None and clip.asf:
        asf = catalog.root / clip.asf
    if asf is not None:
        asf = existing_file("asf", asf, option=False, error=InputError)
    try:
        if rig:
            the_rig = load_rig(rig)
        elif clip is not None:
            the_rig = load_rig(clip.skeleton)
        else:
            the_rig = rig_for(load_motion(path, asf=asf))
        units = "auto" if the_rig.units in ("asf", "auto") else the_rig.units
        native = load_motion(path, asf=asf, units=units)
        if has_tpose_first_frame(native):  # a calibration pose glued on, as the catalog drops
            native = native.slice(1)
        if fps is not None:
            native = native.resample(fps)
        native.name = clip.key if clip is not None else path.stem
        tpose = build_tpose(the_rig, native)
        canonical = to_canonical(native, tpose=tpose)
    except MotionFormatError as e:
        raise InputError(str(e)) from None
    except (KeyError, ValueError) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else str(e)
        raise InputError(f"{what} {path}: {msg}") from None
    # written back in the unit the rig reads (a rig that guesses reads centimetres back)
    out_units = "cm" if units == "auto" else units
    _check_plausible(canonical, what, path)
    return LoadedMotion(native, canonical, tpose, clip.key if clip is not None else None, out_units)


def load_recording(
    path: str | os.PathLike, units: str | None = None, up: str | None = None
) -> Recording:
    """A marker recording of any type (.csv, .npz, .c3d, .trc: `io.marker_files`), its errors
    as InputError. units / up: how to read a C3D/TRC that does not say (None: its format's
    default)."""

    path = existing_file("markers", path, option=False, error=InputError)
    try:
        return read_marker_file(path, units=units, up=up)
    except (ValueError, OSError) as e:
        raise InputError(str(e)) from None


def in_world_frame(path: str | os.PathLike) -> bool:
    """Whether the reader of this file already turned it into the canonical world (C3D, TRC)."""
    return Path(path).suffix.lower() in (".c3d", ".trc")


def _rotate_up(rec: Recording, up: str | None) -> Recording:
    """A .csv/.npz recording's world turned Y up (`up` y, z, or None for y)."""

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
    return rec if in_world_frame(path) else _rotate_up(rec, up)


def _markerset_hint(names: list[str]) -> str:
    """Which markerset of conf/markerset/ has exactly these marker names, as advice."""

    for path in sorted((config_dir() / "markerset").glob("*.yaml")):
        try:
            if set(load_markerset(path.stem).names) == set(names):
                return f"markerset={path.stem} has exactly these markers"
        except (KeyError, ValueError, TypeError):
            continue
    return "choose the markerset with markerset=..., or rename the recording's markers"


def _calibration_notes(path: str, frames: int, wanted: int) -> list[str]:
    """A recording too short to calibrate on is an InputError; one shorter than
    `calibration_frames` a note (the body is calibrated on fewer poses)."""
    if frames < MIN_CALIBRATION_FRAMES:
        raise InputError(
            f"markers {path}: {frames} frame(s); calibrating a physical markerset needs at "
            f"least {MIN_CALIBRATION_FRAMES} (calibration_frames={wanted})"
        )
    if frames < wanted:
        return [
            f"the recording has {frames} frames, fewer than calibration_frames={wanted}: the "
            "body is calibrated on those (its bone lengths less certain)"
        ]
    return []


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
            src = LoadedMotion(
                src.native.slice(0, n), ref.slice(0, n), src.tpose, src.key, src.units
            )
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
        rec = rec if in_world_frame(cfg.markers) else _rotate_up(rec, cfg.markers_up)
    else:
        rec, notes = read_markers(cfg.markers, markerset, cfg.markers_up, recording), []
    rate = rec.fps
    rec = rec.resample(prior_fps)  # the prior's window spans its own rate's frames
    if rec.fps != rate:
        notes.append(f"the recording at {rate:g} fps resampled to the prior's {prior_fps:g} fps")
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
    if physical is not None and cfg.calibration_frames:
        notes = [
            *notes,
            *_calibration_notes(cfg.markers, pos.shape[0], int(cfg.calibration_frames)),
        ]
    prep = Prepared(Path(cfg.markers).stem, rec.fps, pos, rot, None, notes=list(notes))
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
        prep.skeleton, scale = template_skeleton(pos, markerset)
        h, (lo, hi) = body_height(prep.skeleton), PLAUSIBLE_HEIGHT
        if not lo <= h <= hi:
            raise InputError(
                f"markers {cfg.markers}: the markers span a body {h:.2f} m tall, outside "
                f"{lo:g}-{hi:g} m: wrong length units? (markers_units=m|cm|mm)"
            )
        if physical is None or not cfg.calibration_frames:
            prep.notes.append(
                f"no skeleton= given: the template body scaled by {scale:.3f} to the markers "
                "(pass skeleton=<a motion file of the subject> for its own bone lengths)"
            )
    return prep
