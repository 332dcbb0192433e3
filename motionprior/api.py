"""The one-call Python API: what the commands do, as functions that return objects.

    import motionprior
    prior = motionprior.fit_prior("fa", data="walking", db="self", limit=4)   # -> Prior
    motion = motionprior.reconstruct("take.c3d", prior=prior)                 # -> Motion

Both compose the same config as the commands (motionprior/conf, with `overrides` in the
commands' spelling, e.g. ["recon.prior_weight=0.5"]) and run the same steps
(motionprior.fit.fit, motionprior.reconstruct's read_input / get_prior / solve), so a call
and a command with the same options give the same result. Errors are ConfigError /
InputError with one line naming the option or the file.
"""

from __future__ import annotations

import importlib
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from omegaconf import DictConfig

    from motionprior.data.io.recording import Recording
    from motionprior.data.motion import Motion
    from motionprior.data.skeleton import Skeleton
    from motionprior.priors.bundle import Prior

MOTION_SUFFIXES = (".bvh", ".amc")
PathLike = str | os.PathLike


def compose_config(name: str, overrides: Sequence[str] = ()) -> DictConfig:
    """The command `name`'s config (`fit`, `reconstruct`, `config` for motionprior-eval) with
    `overrides`, checked as the commands check them (an unknown option is a ConfigError)."""
    from hydra import compose, initialize_config_dir

    from motionprior.cli.overrides import check_overrides
    from motionprior.data.paths import config_dir

    check_overrides(list(overrides), name)
    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        return compose(name, overrides=list(overrides))


def fit_prior(
    prior: str = "fa",
    data: str = "walking",
    db: str = "self",
    *,
    limit: int | None = None,
    out: PathLike | None = None,
    overrides: Sequence[str] = (),
) -> Prior:
    """Fit a prior on catalog clips, as `motionprior-fit prior=... data=... data.db=...` does.

    prior: a family (fa, ppca, ksubspaces, isotropic, diag, full); data: a category (its
    clips with db="self", every clip with db="whole"); limit: only the first clips of that
    selection (a quick try); out: the folder for prior.pt (default the command's,
    <runs>/priors/<prior>-<data>-<db>). Returns the Prior (also saved, self-describing, in
    out/prior.pt)."""
    from motionprior.config import check_fit_config, checked
    from motionprior.fit import fit
    from motionprior.priors.bundle import Prior

    args = [f"prior={prior}", f"data={data}", f"data.db={db}", *overrides]
    if limit is not None:
        args.append(f"data.limit={int(limit)}")
    if out is not None:
        args.append(f"out={Path(out).expanduser().resolve()}")
    cfg = compose_config("fit", args)
    checked(check_fit_config, cfg)
    folder = fit(cfg)
    return Prior.load(Path(folder) / "prior.pt")


def _as_recording(markers: Any, names: list[str], fps: float | None) -> Recording:
    """Arrays as a Recording: positions (T, M, 3), or (positions, rotations (T, M, 3, 3))."""
    from motionprior.data.io.recording import Recording
    from motionprior.errors import InputError

    rot = None
    if isinstance(markers, tuple):
        markers, rot = markers
    pos = np.asarray(markers, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[1:] != (len(names), 3):
        raise InputError(f"markers: positions of shape (T, {len(names)}, 3), got {pos.shape}")
    if rot is not None:
        rot = np.asarray(rot, dtype=np.float64)
        if rot.shape != (*pos.shape[:2], 3, 3):
            raise InputError(
                f"markers: rotations of shape {(*pos.shape[:2], 3, 3)}, got {rot.shape}"
            )
    if fps is None:
        raise InputError("markers given as arrays: give their rate, fps=...")
    return Recording(pos, rot, list(names), float(fps))


def reconstruct(
    markers: PathLike | Recording | np.ndarray | tuple[np.ndarray, np.ndarray],
    prior: PathLike | Prior | str = "fa",
    markerset: str = "sparse6",
    skeleton: PathLike | Skeleton | None = None,
    *,
    fps: float | None = None,
    orientations: bool = True,
    overrides: Sequence[str] = (),
    progress: bool = False,
) -> Motion:
    """Full-body motion from markers, MAP under a motion prior (motionprior-reconstruct).

    markers: a recording file (.csv, .npz, .c3d, .trc), a Recording, a motion file (.bvh,
        .amc: its markers synthesised with the markerset), or arrays in the canonical world
        (metres, Y up): positions (T, M, 3) with NaN where missing, or (positions, rotations
        (T, M, 3, 3)), in the markerset's marker order, with `fps`.
    prior: a prior file (motionprior-fit's prior.pt), a Prior, or a family name (fa, ppca,
        ..., none for plain IK) fitted on the catalog's clips and cached, as the command does
        without prior_file= (see `overrides`: data=, data.db=, train.limit=).
    markerset: sparse6 (head, pelvis, wrists, ankles: positions and orientations; without
        orientations it is much less accurate), full18, or a physical set (cmu41,
        plugin_gait; with overrides=["virtual=sparse6"] to solve on its virtual markers).
    skeleton: the subject's body, a motion file or a canonical Skeleton (default: a motion
        file input's own body, else a template body scaled, or calibrated for a physical
        set, to the markers).
    fps: the rate of array markers, or the rate to resample a motion file input to.
    orientations: use the markers' orientations when they have them.

    Returns the Motion on the canonical body: local_rotations (T, 22, 3, 3), root_positions
    (T, 3) metres, at the recording's rate.
    """
    pipeline = importlib.import_module("motionprior.reconstruct")  # the module, not this
    from motionprior.data.io.recording import Recording
    from motionprior.data.skeleton import Skeleton
    from motionprior.priors.bundle import Prior

    args = [f"markerset={markerset}", f"orientations={str(bool(orientations)).lower()}"]
    args += [f"progress={str(bool(progress)).lower()}", "video=false"]
    given: Prior | None = prior if isinstance(prior, Prior) else None
    if given is None and Path(os.fspath(prior)).suffix == ".pt":
        args.append(f"prior_file={Path(prior).expanduser().resolve()}")
    elif given is None:
        args.append(f"prior={prior}")
    recording: Recording | None = None
    if isinstance(markers, str | os.PathLike):
        path = Path(markers).expanduser().resolve()
        key = "input" if path.suffix.lower() in MOTION_SUFFIXES else "markers"
        args.append(f"{key}={path}")
        if fps is not None and key == "input":
            args.append(f"fps={fps}")
    else:
        from motionprior.recon.markers import load_markerset

        if isinstance(markers, Recording):
            recording = markers
        else:
            names = list(load_markerset(markerset).names)
            recording = _as_recording(markers, names, fps)
        # named for the messages; an in-memory recording is in the canonical world already
        args.append("markers=recording.npz")
    if isinstance(skeleton, str | os.PathLike):
        args.append(f"skeleton={Path(skeleton).expanduser().resolve()}")
    with tempfile.TemporaryDirectory() as tmp:  # nothing is kept: the Motion is returned
        if given is not None:  # through its file, as the command reads it
            given.save(Path(tmp) / "prior.pt")
            args.append(f"prior_file={Path(tmp) / 'prior.pt'}")
        cfg = compose_config("reconstruct", [*args, f"out={tmp}", *overrides])
        prep, ms, physical, catalog, meta = pipeline.read_input(cfg, recording)
        if isinstance(skeleton, Skeleton):
            prep.skeleton, prep.body_given = skeleton, True
        model, feat, recon, _ = pipeline.get_prior(cfg, prep, catalog, meta)
        return pipeline.solve(cfg, prep, ms, physical, model, feat, recon).motion
