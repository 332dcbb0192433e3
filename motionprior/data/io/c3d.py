"""C3D marker files (the biomechanics standard binary format) <-> `Recording`.

Read and written through `ezc3d` (PyPI ``ezc3d``), not ``c3d``: ezc3d is the maintained
reader of the C3D spec in C++ (Intel/DEC/MIPS float and integer files, multi-block LABELS2..,
analog data kept apart), used by OpenSim/Biorbd tooling, and it fails loudly on a malformed
file (``c3d`` reads what it can and warns). Only the point (marker) data is used.

Reading (`read_c3d`) turns the file into the canonical world frame: metres, Y up.

- Units: ``POINT:UNITS`` (``mm``, ``cm``, ``m``) where the file has it, else the `units` option
  (default ``mm``, what almost every capture system writes).
- Axes: the file's ``POINT:X_SCREEN`` / ``POINT:Y_SCREEN`` (e.g. ``+X`` / ``+Z``: the lab axis
  drawn to the right and the one drawn up, i.e. Z up) where present, else the `up` option
  (default ``z``, with X to the right). The lab axes are rotated so that the screen-up axis
  becomes +Y and screen-right +X (a proper rotation; the heading is arbitrary anyway).
- A sample is missing (NaN) where the file stores NaN, or its residual is negative (the C3D
  convention for an invalid point), or all three coordinates are exactly 0 with residual 0
  (what several exporters write for a gap).
- Labels are kept; a common ``Subject:`` prefix (Vicon Nexus) is removed when every label
  has it.

Malformed files raise `MotionFormatError` (one line naming the file); nothing is returned
from a file that could not be read completely: ezc3d reads a truncated file's whole frames and
lowers its frame count to match, so the frame count of the file's own header (first and last
frame, read here) is checked against the frames read.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np

from motionprior.data.files import atomic_path
from motionprior.data.io.errors import MotionFormatError
from motionprior.data.io.recording import UNITS, Recording

_AXES = {"+X": (0, 1.0), "-X": (0, -1.0), "+Y": (1, 1.0), "-Y": (1, -1.0), "+Z": (2, 1.0)}
_AXES["-Z"] = (2, -1.0)


def _axis(name: str) -> np.ndarray:
    i, s = _AXES[name]
    v = np.zeros(3)
    v[i] = s
    return v


def lab_to_world(x_screen: str = "+X", y_screen: str = "+Z") -> np.ndarray:
    """(3, 3) rotation taking lab coordinates to the canonical world (Y up): the lab axis
    `y_screen` becomes +Y, `x_screen` becomes +X, and their cross product +Z."""
    xs, ys = str(x_screen).strip().upper(), str(y_screen).strip().upper()
    if xs not in _AXES or ys not in _AXES:
        raise ValueError(f"axes must be one of {sorted(_AXES)}, got X_SCREEN={xs}, Y_SCREEN={ys}")
    x, y = _axis(xs), _axis(ys)
    if abs(x @ y) > 0.5:
        raise ValueError(f"X_SCREEN={xs} and Y_SCREEN={ys} are the same axis")
    return np.stack([x, y, np.cross(x, y)])  # rows: the world axes in lab coordinates


def _up_option(up: str) -> tuple[str, str]:
    """(X_SCREEN, Y_SCREEN) for the `up` option: 'z' (+X right, +Z up) or 'y' (+X, +Y)."""
    u = str(up).strip().lower()
    if u not in ("y", "z"):
        raise ValueError(f"up must be y or z, got {up!r}")
    return ("+X", "+Z") if u == "z" else ("+X", "+Y")


_MAX_HEADER_FRAME = 65535  # a 16-bit header word: longer files say their length elsewhere


def header_frames(path: str | os.PathLike) -> int | None:
    """The number of frames the C3D header (its first 512-byte block) declares: last frame -
    first frame + 1 (16-bit words 4 and 5, big-endian on MIPS files); None where the header
    is not a C3D header or the count does not fit its 16 bits."""
    with open(path, "rb") as f:
        head = f.read(512)
        if len(head) < 512 or head[1] != 0x50:
            return None
        f.seek((head[0] - 1) * 512 + 3)  # the parameter section's processor type byte
        proc = f.read(1)
    words = struct.unpack((">" if proc == b"\x56" else "<") + "256H", head)
    first, last = words[3], words[4]
    if last >= _MAX_HEADER_FRAME or last < first:
        return None
    return last - first + 1


def _param(params: dict, group: str, name: str):
    try:
        return params[group][name]["value"]
    except (KeyError, TypeError):
        return None


def _text(value) -> str | None:
    if value is None:
        return None
    if isinstance(value, (list, tuple)):
        value = value[0] if len(value) else None
    return None if value is None or not str(value).strip() else str(value).strip()


def read_c3d(
    path: str | os.PathLike, *, units: str = "mm", up: str = "z", strip_prefix: bool = True
) -> Recording:
    """The markers of a C3D file as a Recording: positions (T, M, 3) metres, Y up, NaN where
    missing; no orientations. `units` / `up` are used only where the file does not say
    (POINT:UNITS, POINT:X_SCREEN/Y_SCREEN). Raises MotionFormatError on a malformed file."""
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise MotionFormatError(path, "no such C3D file")
    try:
        c = ezc3d.c3d(str(path))
        params = c["parameters"]
        pts = np.asarray(c["data"]["points"], dtype=np.float64)  # (4, M, T)
        res = c["data"]["meta_points"]["residuals"]
        res = None if res is None else np.asarray(res, dtype=np.float64)  # (1, M, T)
    except (OSError, RuntimeError, ValueError, IndexError, KeyError) as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise MotionFormatError(path, f"not a readable C3D file ({msg})") from None
    labels: list[str] = []
    for key in ["LABELS"] + [f"LABELS{k}" for k in range(2, 100)]:
        v = _param(params, "POINT", key)
        if v is None:
            if key != "LABELS":
                break
            continue
        labels += [str(s).strip() for s in v]
    if pts.ndim != 3 or pts.shape[0] < 3 or pts.shape[1] == 0 or pts.shape[2] == 0:
        raise MotionFormatError(path, f"no marker data (points array {pts.shape})")
    M, T = pts.shape[1], pts.shape[2]
    declared = header_frames(path)
    if declared is not None and T < declared:
        raise MotionFormatError(
            path, f"truncated: its header declares {declared} frames, the file holds {T}"
        )
    labels = labels[:M]
    if len(labels) < M:
        raise MotionFormatError(path, f"{M} points but only {len(labels)} POINT:LABELS")
    if strip_prefix and labels and all(":" in n for n in labels):
        prefixes = {n.split(":", 1)[0] for n in labels}
        short = [n.split(":", 1)[1] for n in labels]
        if len(prefixes) == 1 and len(set(short)) == M:
            labels = short
    if len(set(labels)) != M or any(not n for n in labels):
        dup = sorted({n for n in labels if labels.count(n) > 1})
        raise MotionFormatError(path, f"POINT:LABELS are empty or not unique (duplicates {dup})")
    rate = _param(params, "POINT", "RATE")
    fps = float(np.asarray(rate).ravel()[0]) if rate is not None and np.size(rate) else 0.0
    if not (np.isfinite(fps) and fps > 0):
        raise MotionFormatError(path, f"POINT:RATE must be a positive frame rate, got {fps}")
    unit = _text(_param(params, "POINT", "UNITS")) or units
    if unit.lower() not in UNITS:
        raise MotionFormatError(path, f"POINT:UNITS {unit!r} is not one of {list(UNITS)}")
    xs = _text(_param(params, "POINT", "X_SCREEN"))
    ys = _text(_param(params, "POINT", "Y_SCREEN"))
    try:
        if xs is None or ys is None:
            xs, ys = _up_option(up)
        w = lab_to_world(xs, ys)
    except ValueError as e:
        raise MotionFormatError(path, f"axes: {e}") from None
    xyz = pts[:3].transpose(2, 1, 0)  # (T, M, 3)
    missing = ~np.isfinite(xyz).all(-1)
    if res is not None and res.shape[-2:] == (M, T):
        r = res[0].T  # (T, M)
        missing |= r < 0
        missing |= (xyz == 0).all(-1) & (r == 0)
    pos = xyz * UNITS[unit.lower()] @ w.T
    pos[missing] = np.nan
    return Recording(pos, None, labels, fps)


def write_c3d(
    rec: Recording,
    path: str | os.PathLike,
    *,
    units: str = "mm",
    x_screen: str = "+X",
    y_screen: str = "+Z",
) -> Path:
    """Write the recording's positions as a C3D file in `units`, in the lab frame given by
    (x_screen, y_screen) (default Z up), with those POINT parameters set; missing samples are
    NaN with residual -1. Written under a temporary name and renamed. Returns the path."""
    import ezc3d

    path = Path(path)
    if units.lower() not in UNITS:
        raise ValueError(f"{path}: units {units!r} not one of {list(UNITS)}")
    w = lab_to_world(x_screen, y_screen)
    lab = rec.positions @ w / UNITS[units.lower()]  # world -> lab: w^T p
    T, M = lab.shape[:2]
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(rec.fps)]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(rec.names)
    pts = np.ones((4, M, T))
    pts[:3] = lab.transpose(2, 1, 0)
    missing = rec.missing().T  # (M, T)
    pts[:3, missing] = np.nan
    c["data"]["points"] = pts
    c.add_parameter("POINT", "UNITS", units.lower())
    c.add_parameter("POINT", "X_SCREEN", x_screen.upper())
    c.add_parameter("POINT", "Y_SCREEN", y_screen.upper())
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, ".c3d") as tmp:
        c.write(str(tmp))
    return path
