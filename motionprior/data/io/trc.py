"""OpenSim TRC marker files (tab-separated text) -> `Recording`.

The layout OpenSim, Vicon/Motive exporters and OpenCap write::

    PathFileType  4  (X/Y/Z)  walk.trc
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame  ...
    120.00    120.00      600        41          mm     120.00        1                   ...
    Frame#  Time   LFHD            RFHD            ...
                   X1   Y1   Z1    X2   Y2   Z2    ...
    <blank line, optional>
    1       0.000  712.1 1590.2 ...

Line 2 names the header values of line 3 (any order; `DataRate` required, `Units` (mm, cm,
m) else the `units` option, default mm). Line 4 gives ``Frame#``, ``Time`` and the marker
labels (each over its three columns), line 5 the X/Y/Z column names. An empty cell, ``nan``
or a missing trailing cell is a missing coordinate; a marker with any coordinate missing is
missing in that frame. OpenSim's world is Y up (the default `up="y"`); ``up="z"`` rotates a
Z-up file (+X kept, +Z becomes +Y). Malformed files raise `MotionFormatError` naming the file
and the line.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from motionprior.data.io.c3d import _up_option, lab_to_world
from motionprior.data.io.errors import MotionFormatError, read_text
from motionprior.data.io.recording import UNITS, Recording


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.rstrip("\r\n").split("\t")]


def read_trc(path: str | os.PathLike, *, units: str = "mm", up: str = "y") -> Recording:
    """A TRC file as a Recording: positions (T, M, 3) metres in the canonical world (Y up),
    NaN where missing, labels kept; `units` where the header has no Units."""
    path = Path(path)
    if not path.is_file():
        raise MotionFormatError(path, "no such TRC file")
    lines = read_text(path)
    if not lines[0].startswith("PathFileType"):
        raise MotionFormatError(path, "not a TRC file (line 1 must start with PathFileType)", 1)
    if len(lines) < 5:
        raise MotionFormatError(path, f"{len(lines)} lines: a TRC needs 5 header lines", 1)
    keys, vals = _cells(lines[1]), _cells(lines[2])
    header = {k: v for k, v in zip(keys, vals, strict=False) if k}
    if "DataRate" not in header:
        raise MotionFormatError(path, f"no DataRate in the header (keys {keys})", 2)
    try:
        fps = float(header["DataRate"])
    except ValueError:
        fps = math.nan
    if not (math.isfinite(fps) and fps > 0):
        raise MotionFormatError(path, f"DataRate {header['DataRate']!r} is not a positive rate", 3)
    unit = (header.get("Units") or units).strip().lower()
    if unit not in UNITS:
        raise MotionFormatError(path, f"Units {unit!r} is not one of {list(UNITS)}", 3)
    names_row = _cells(lines[3])
    if [c.lower() for c in names_row[:2]] != ["frame#", "time"]:
        raise MotionFormatError(
            path, f"line 4 must start with Frame#, Time, got {names_row[:2]}", 4
        )
    labels = [c for c in names_row[2:] if c]
    if not labels:
        raise MotionFormatError(path, "no marker labels on line 4", 4)
    if len(set(labels)) != len(labels):
        dup = sorted({n for n in labels if labels.count(n) > 1})
        raise MotionFormatError(path, f"marker labels appear twice: {dup}", 4)
    M = len(labels)
    if "NumMarkers" in header:
        try:
            declared = int(float(header["NumMarkers"]))
        except ValueError:
            declared = -1
        if declared != M:
            raise MotionFormatError(
                path, f"NumMarkers is {header['NumMarkers']} but line 4 has {M} labels", 3
            )
    rows = []
    for n, line in enumerate(lines[5:], start=6):
        if not line.strip():
            continue
        cells = _cells(line)
        if len(cells) > 2 + 3 * M and any(cells[2 + 3 * M :]):
            raise MotionFormatError(path, f"{len(cells)} cells for {M} markers (2 + 3 each)", n)
        cells = (cells + [""] * (2 + 3 * M))[: 2 + 3 * M]
        row = np.empty(3 * M)
        for c, s in enumerate(cells[2:]):
            if not s or s.lower() == "nan":
                row[c] = np.nan
                continue
            try:
                row[c] = float(s)
            except ValueError:
                raise MotionFormatError(
                    path,
                    f"column {c + 3} ({labels[c // 3]} {'XYZ'[c % 3]}): {s!r} is not a number",
                    n,
                ) from None
            if not math.isfinite(row[c]):
                raise MotionFormatError(path, f"column {c + 3}: {s!r} is not finite", n)
        rows.append(row)
    if not rows:
        raise MotionFormatError(path, "no frames after the header")
    xyz = np.stack(rows).reshape(len(rows), M, 3)
    xyz[~np.isfinite(xyz).all(-1)] = np.nan
    try:
        w = lab_to_world(*_up_option(up))
    except ValueError as e:
        raise MotionFormatError(path, str(e)) from None
    return Recording(xyz * UNITS[unit] @ w.T, None, labels, fps)


def write_trc(rec: Recording, path: str | os.PathLike, *, units: str = "mm") -> Path:
    """Write the positions as an OpenSim TRC (Y up, `units`); missing samples as empty cells."""
    path = Path(path)
    s = UNITS[units]
    T, M = rec.num_frames, rec.num_markers
    out = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
        "\tOrigNumFrames",
        f"{rec.fps:.6g}\t{rec.fps:.6g}\t{T}\t{M}\t{units}\t{rec.fps:.6g}\t1\t{T}",
        "Frame#\tTime\t" + "\t".join(f"{n}\t\t" for n in rec.names).rstrip("\t"),
        "\t\t" + "\t".join(f"X{k + 1}\tY{k + 1}\tZ{k + 1}" for k in range(M)),
        "",
    ]
    for t in range(T):
        cells = ["" if math.isnan(v) else f"{v:.6f}" for v in (rec.positions[t] / s).ravel()]
        out.append(f"{t + 1}\t{t / rec.fps:.6f}\t" + "\t".join(cells))
    path.write_text("\n".join(out) + "\n")
    return path
