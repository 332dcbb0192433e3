"""Marker recordings on disk: time x marker x (position, optional orientation), CSV or NPZ.

A recording is what a capture system (or `examples/make_recording.py`) gives the
reconstruction: T frames at a fixed rate, M named markers, each sample a position and
optionally an orientation, NaN where the sample is missing. Positions are in the canonical
world frame (Y up; see `motionprior.data.canonical`); an orientation is the rotation taking the
marker's local frame to the world (for a virtual marker, its joint's global rotation).

CSV (``.csv``), version 1::

    # motionprior markers v1 fps=120 units=m
    frame,time,head.px,head.py,head.pz,pelvis.px,pelvis.py,pelvis.pz
    0,0,0.012,1.642,0.031,0.004,0.981,0.020
    1,0.008333,0.013,1.641,0.034,,,
    2,0.016667,nan,nan,nan,0.006,0.982,0.026

- Line 1 is the header: ``# motionprior markers v1`` then ``key=value`` fields, both
  required: ``fps`` (frames per second, > 0) and ``units`` of the positions (``m``, ``cm`` or
  ``mm``; they are converted to metres on reading). No other keys.
- Line 2 names the columns: ``frame``, ``time``, then per marker, in order, ``<name>.px``,
  ``<name>.py``, ``<name>.pz`` and, when the recording has orientations, ``<name>.qw``,
  ``<name>.qx``, ``<name>.qy``, ``<name>.qz`` (a unit quaternion, scalar first). Either every
  marker has the four quaternion columns or none has. Marker names are unique and contain no
  comma.
- Then one row per frame. ``frame`` is an integer counting up by one (the first may be any
  number; a dropped frame is a row with its frame and time and empty marker cells, not a gap);
  ``time`` is seconds (informative, written as frame / fps; required, not checked against fps).
  In marker columns an empty cell or ``nan`` (any case) is a missing value; a position is
  missing as a whole (all three cells), a quaternion too (all four), and a quaternion given must
  have norm 1 within 1e-3 (it is then normalised). Other lines starting with ``#`` and blank
  lines are ignored.

NPZ (``.npz``, ``numpy.savez``), the same content as arrays:

- ``positions``: (T, M, 3) float, NaN where missing, in ``units``.
- ``quaternions`` (optional): (T, M, 4) float, w, x, y, z (scalar first), NaN where missing.
- ``names``: (M,) strings. ``fps``: scalar > 0. ``units``: ``"m"``, ``"cm"`` or ``"mm"``.
- ``format`` (optional, written by `write_recording`): ``"motionprior markers v1"``.

`read_recording` gives a `Recording` in metres with orientations as (T, M, 3, 3) rotation
matrices; `write_recording` writes either format (by extension) atomically. Malformed input
raises ValueError naming the file and the line and column (CSV) or the array and index (NPZ).
"""

from __future__ import annotations

import csv
import io
import math
import os
import zipfile
from pathlib import Path

import numpy as np

from motionprior.data.files import atomic_path
from motionprior.data.io.marker_data import (
    QUAT_TOL,
    UNITS,
    Recording,
    check_unit_quaternions,
    normalised,
    quaternions_to_rotations,
    rotations_to_quaternions,
    unit_scale,
)

__all__ = [
    "MAGIC",
    "QUAT_TOL",
    "UNITS",
    "Recording",
    "quaternions_to_rotations",
    "read_recording",
    "rotations_to_quaternions",
    "write_recording",
]

MAGIC = "motionprior markers v1"
_POS = ("px", "py", "pz")
_QUAT = ("qw", "qx", "qy", "qz")


# -- reading -------------------------------------------------------------------------------


def read_recording(path: str | os.PathLike) -> Recording:
    """Read a .csv or .npz recording (module docstring) into metres and rotation matrices.

    Raises FileNotFoundError if the file does not exist, ValueError (naming the file and the
    line/column or array/index) if it is malformed.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in (".csv", ".npz"):
        raise ValueError(f"{path}: unknown recording type {ext!r} (expected .csv or .npz)")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such recording file")
    return _read_csv(path) if ext == ".csv" else _read_npz(path)


def _parse_header(path: Path, line: str) -> tuple[float, float]:
    """(fps, metres per unit) from line 1."""
    text = line.strip()
    if not text.startswith("#") or not text[1:].strip().startswith(MAGIC):
        raise ValueError(
            f"{path}:1: not a motionprior marker CSV: line 1 must start with '# {MAGIC}' "
            f"(got {line.strip()[:60]!r})"
        )
    fields: dict[str, str] = {}
    for tok in text[1:].strip()[len(MAGIC) :].split():
        key, eq, value = tok.partition("=")
        if not eq or not key or not value:
            raise ValueError(f"{path}:1: header field {tok!r} is not key=value")
        if key not in ("fps", "units"):
            raise ValueError(f"{path}:1: unknown header field {key!r} (expected fps=, units=)")
        fields[key] = value
    for key in ("fps", "units"):
        if key not in fields:
            raise ValueError(f"{path}:1: header lacks {key}= (e.g. '# {MAGIC} fps=120 units=m')")
    try:
        fps = float(fields["fps"])
    except ValueError:
        fps = float("nan")
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"{path}:1: fps must be a positive number, got {fields['fps']!r}")
    return fps, unit_scale(fields["units"], f"{path}:1")


def _parse_columns(path: Path, n: int, cols: list[str]) -> tuple[list[str], bool]:
    """Marker names and whether there are quaternions, from the column line (line n)."""
    cols = [c.strip() for c in cols]
    if cols[:2] != ["frame", "time"]:
        raise ValueError(f"{path}:{n}: the first columns must be 'frame,time', got {cols[:2]}")
    rest = cols[2:]
    if not rest:
        raise ValueError(f"{path}:{n}: no marker columns after 'frame,time'")
    with_quat = len(rest) >= 7 and rest[3].endswith(".qw")
    width = 7 if with_quat else 3
    suffixes = _POS + _QUAT if with_quat else _POS
    names: list[str] = []
    for k in range(0, len(rest), width):
        group = rest[k : k + width]
        name = group[0].rpartition(".")[0]
        want = [f"{name}.{s}" for s in suffixes]
        if not name or group != want:
            # name the first column that is not what it should be (columns count from 1)
            wrong = [i for i, (g, w) in enumerate(zip(group, want, strict=False)) if g != w]
            if name and wrong:
                i = wrong[0]
                what = f"column {k + 3 + i} ({group[i]!r}): expected {want[i]!r}"
            else:  # no marker name, or too few columns for the marker
                what = f"column {k + 3} ({group[0]!r}): expected the columns {want}"
            raise ValueError(
                f"{path}:{n}: {what} (every marker has {width} columns: {', '.join(suffixes)})"
            )
        if name in names:
            raise ValueError(f"{path}:{n}: column {k + 3}: marker {name!r} appears twice")
        names.append(name)
    return names, with_quat


def _read_csv(path: Path) -> Recording:
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not a UTF-8 text file ({e.reason} at byte {e.start})") from None
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e.strerror})") from None
    if "\x00" in text:
        raise ValueError(f"{path}: binary data (NUL bytes), not a marker CSV")
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise ValueError(
            f"{path}:1: empty file (expected the header '# {MAGIC} fps=... units=...')"
        )
    fps, scale = _parse_header(path, lines[0])
    rows = [
        (n, line)
        for n, line in enumerate(lines[1:], start=2)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not rows:
        raise ValueError(f"{path}: no column line after the header")
    n_cols, col_line = rows[0]
    names, with_quat = _parse_columns(path, n_cols, next(csv.reader([col_line])))
    columns = ["frame", "time"] + [
        f"{name}.{s}" for name in names for s in (_POS + _QUAT if with_quat else _POS)
    ]
    width = len(columns)
    M, T = len(names), len(rows) - 1
    if T == 0:
        raise ValueError(f"{path}: no frames after the column line (line {n_cols})")
    values = np.empty((T, width - 2))
    last_frame = None
    for t, (n, line) in enumerate(rows[1:]):
        cells = next(csv.reader([line]))
        if len(cells) != width:
            raise ValueError(
                f"{path}:{n}: {len(cells)} cells, but the column line (line {n_cols}) has {width}"
            )
        for c, cell in enumerate(cells):
            s = cell.strip()
            if c >= 2 and (not s or s.lower() == "nan"):
                values[t, c - 2] = np.nan
                continue
            try:
                v = float(s)
            except ValueError:
                v = None
            if v is None or not math.isfinite(v):
                raise ValueError(
                    f"{path}:{n}: column {c + 1} ({columns[c]}): {cell!r} is not a finite number"
                    + (
                        " (leave the cell empty or write nan for a missing sample)"
                        if c >= 2
                        else ""
                    )
                )
            if c == 0:
                if v != int(v):
                    raise ValueError(f"{path}:{n}: column 1 (frame): {cell!r} is not an integer")
                if last_frame is not None and int(v) != last_frame + 1:
                    raise ValueError(
                        f"{path}:{n}: column 1 (frame): frame {int(v)} follows {last_frame} "
                        "(frames count up by one; a dropped frame is a row with empty marker cells)"
                    )
                last_frame = int(v)
            elif c >= 2:
                values[t, c - 2] = v
    per = 7 if with_quat else 3
    block = values.reshape(T, M, per)
    line_of = [n for n, _ in rows[1:]]
    _check_whole(path, block[..., :3], names, "position", _POS, per, 0, line_of)
    positions = block[..., :3] * scale
    rotations = None
    if with_quat:
        quat = block[..., 3:]
        _check_whole(path, quat, names, "quaternion", _QUAT, per, 3, line_of)
        check_unit_quaternions(
            quat,
            names,
            lambda t, m: (
                f"{path}:{line_of[t]}: columns {6 + 7 * m}-{9 + 7 * m} "
                f"({names[m]}.qw-qz), marker {names[m]!r}"
            ),
        )
        rotations = quaternions_to_rotations(normalised(quat))
    return Recording(positions, rotations, names, fps)


def _check_whole(
    path: Path,
    block: np.ndarray,
    names: list[str],
    what: str,
    suffixes: tuple[str, ...],
    per: int,
    first: int,
    line_of: list[int],
) -> None:
    """A sample is given or missing as a whole: no position with only some coordinates.

    block: (T, M, k) values of one kind; per: columns per marker; first: offset of the kind."""
    nan = np.isnan(block)
    partial = nan.any(-1) & ~nan.all(-1)
    if partial.any():
        t, m = np.argwhere(partial)[0]
        k = int(np.argmax(nan[t, m]))
        col = 3 + m * per + first + k
        raise ValueError(
            f"{path}:{line_of[t]}: column {col} ({names[m]}.{suffixes[k]}): {what} of marker "
            f"{names[m]!r} is partly missing (leave all its cells empty, or fill them all)"
        )


def _read_npz(path: Path) -> Recording:
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path}: not a readable NPZ archive (not a zip file)")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except ValueError as e:
        if "allow_pickle" in str(e):
            raise ValueError(
                f"{path}: holds object arrays (pickled); store names as a string array "
                "(e.g. np.array(names, dtype=str))"
            ) from None
        raise ValueError(f"{path}: not a readable NPZ archive ({e})") from None
    except (OSError, zipfile.BadZipFile, EOFError) as e:
        raise ValueError(f"{path}: not a readable NPZ archive ({e})") from None
    if not isinstance(arrays, dict) or not arrays:
        raise ValueError(f"{path}: empty NPZ archive")
    fmt = arrays.get("format")
    if fmt is not None and str(fmt) != MAGIC:
        raise ValueError(f"{path}: array 'format' is {str(fmt)!r}, expected {MAGIC!r}")
    for key in ("positions", "names", "fps", "units"):
        if key not in arrays:
            raise ValueError(
                f"{path}: no array {key!r} (a recording has positions, names, fps, units "
                f"and optionally quaternions; found {sorted(arrays)})"
            )
    known = {"positions", "quaternions", "names", "fps", "units", "format"}
    extra = sorted(set(arrays) - known)
    if extra:
        raise ValueError(f"{path}: unknown array(s) {extra} (expected {sorted(known)})")
    pos = _float_array(path, arrays["positions"], "positions")
    if pos.ndim != 3 or pos.shape[2] != 3:
        raise ValueError(f"{path}: array 'positions' must be (T, M, 3), got {pos.shape}")
    T, M = pos.shape[:2]
    if T == 0 or M == 0:
        raise ValueError(f"{path}: array 'positions' is empty {pos.shape}")
    names_arr = arrays["names"]
    if names_arr.dtype.kind not in "US" or names_arr.shape != (M,):
        raise ValueError(
            f"{path}: array 'names' must be ({M},) strings, got {names_arr.shape} "
            f"of dtype {names_arr.dtype}"
        )
    names = [n.decode() if isinstance(n, bytes) else str(n) for n in names_arr.tolist()]
    if len(set(names)) != M:
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"{path}: array 'names': duplicate marker names {dup}")
    fps_arr = arrays["fps"]
    try:
        fps = float(fps_arr) if fps_arr.size == 1 and fps_arr.dtype.kind in "iuf" else math.nan
    except (TypeError, ValueError):
        fps = math.nan
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(
            f"{path}: array 'fps' must be one positive number, got {fps_arr.tolist()!r}"
        )
    units = arrays["units"]
    if units.dtype.kind not in "US" or units.size != 1:
        raise ValueError(f"{path}: array 'units' must be one string, got {units.tolist()!r}")
    scale = unit_scale(str(units.reshape(()).item()), f"{path}: array 'units'")
    _check_inf(path, pos, "positions", names)
    _check_whole_samples(path, pos, "positions", names)
    rotations = None
    if "quaternions" in arrays:
        quat = _float_array(path, arrays["quaternions"], "quaternions")
        if quat.shape != (T, M, 4):
            raise ValueError(f"{path}: array 'quaternions' must be ({T}, {M}, 4), got {quat.shape}")
        _check_inf(path, quat, "quaternions", names)
        _check_whole_samples(path, quat, "quaternions", names)
        check_unit_quaternions(
            quat,
            names,
            lambda t, m: f"{path}: array 'quaternions'[{t}, {m}] (frame {t}, marker {names[m]!r})",
        )
        rotations = quaternions_to_rotations(normalised(quat))
    return Recording(pos * scale, rotations, names, fps)


def _float_array(path: Path, a: np.ndarray, key: str) -> np.ndarray:
    if a.dtype.kind not in "iuf":
        raise ValueError(f"{path}: array {key!r} must hold numbers, got dtype {a.dtype}")
    return a.astype(np.float64)


def _check_whole_samples(path, arr: np.ndarray, what: str, names: list[str]) -> None:
    """A (T, M, k) sample is missing as a whole (all NaN) or present: never partly NaN."""
    nan = np.isnan(arr)
    partial = nan.any(-1) & ~nan.all(-1)
    if partial.any():
        t, m = np.argwhere(partial)[0]
        raise ValueError(
            f"{path}: array '{what}'[{t}, {m}] (frame {t}, marker {names[m]!r}) is partly NaN"
        )


def _check_inf(path: Path, a: np.ndarray, key: str, names: list[str]) -> None:
    bad = np.isinf(a)
    if bad.any():
        t, m = np.argwhere(bad)[0][:2]
        raise ValueError(
            f"{path}: array {key!r}[{t}, {m}] (frame {t}, marker {names[m]!r}) is infinite "
            "(use NaN for a missing sample)"
        )


# -- writing -------------------------------------------------------------------------------


def write_recording(rec: Recording, path: str | os.PathLike, units: str = "m") -> Path:
    """Write `rec` as .csv or .npz (by extension) with positions in `units`; returns the path.

    The file is written under a temporary name and renamed: an interrupted write never leaves
    a file that looks complete.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in (".csv", ".npz"):
        raise ValueError(f"{path}: unknown recording type {ext!r} (expected .csv or .npz)")
    scale = unit_scale(units, str(path))
    if any("," in n or "\n" in n or not n.strip() for n in rec.names):
        raise ValueError(f"{path}: marker names must be non-empty and contain no comma or newline")
    pos = rec.positions / scale
    quat = None if rec.rotations is None else rotations_to_quaternions(rec.rotations)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, ext) as tmp:
        if ext == ".npz":
            arrays = {
                "format": np.array(MAGIC),
                "positions": pos,
                "names": np.array(rec.names, dtype=str),
                "fps": np.array(rec.fps),
                "units": np.array(units.lower()),
            }
            if quat is not None:
                arrays["quaternions"] = quat
            np.savez(tmp, **arrays)
        else:
            tmp.write_text(_csv_text(rec, pos, quat, units.lower()), encoding="utf-8")
    return path


def _csv_text(rec: Recording, pos: np.ndarray, quat: np.ndarray | None, units: str) -> str:
    T, M = pos.shape[:2]
    per = _POS + _QUAT if quat is not None else _POS
    buf = io.StringIO()
    buf.write(f"# {MAGIC} fps={rec.fps:.10g} units={units}\n")
    buf.write(",".join(["frame", "time"] + [f"{n}.{s}" for n in rec.names for s in per]) + "\n")
    values = pos if quat is None else np.concatenate([pos, quat], axis=-1)
    flat = values.reshape(T, -1)
    for t in range(T):
        cells = ["" if math.isnan(v) else f"{v:.9g}" for v in flat[t].tolist()]
        buf.write(f"{t},{t / rec.fps:.9g}," + ",".join(cells) + "\n")
    return buf.getvalue()
