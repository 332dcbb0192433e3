"""Marker data in memory: the Recording type (T frames x M named markers, positions and
optional orientations), quaternion <-> rotation conversions and units.

The file formats (motionprior.data.io.recording: CSV / NPZ; c3d, trc) read into and write
from this type.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001}  # metres per unit
QUAT_TOL = 1e-3  # |norm - 1| accepted for a quaternion (rounding in a text file)


@dataclass
class Recording:
    """T frames of M named markers.

    positions: (T, M, 3) metres in the world (Y up), NaN where a sample is missing.
    rotations: (T, M, 3, 3) marker orientations (marker frame -> world), NaN where missing;
               None for a position-only recording.
    names:     M unique marker names.
    fps:       frames per second.
    """

    positions: np.ndarray
    rotations: np.ndarray | None
    names: list[str]
    fps: float

    def __post_init__(self) -> None:
        self.positions = np.asarray(self.positions, dtype=np.float64)
        self.names = [str(n) for n in self.names]
        if self.positions.ndim != 3 or self.positions.shape[2] != 3:
            raise ValueError(f"positions must be (T, M, 3), got {self.positions.shape}")
        T, M = self.positions.shape[:2]
        if len(self.names) != M:
            raise ValueError(f"{len(self.names)} names for {M} markers")
        if len(set(self.names)) != M:
            raise ValueError(f"marker names are not unique: {self.names}")
        if self.rotations is not None:
            self.rotations = np.asarray(self.rotations, dtype=np.float64)
            if self.rotations.shape != (T, M, 3, 3):
                raise ValueError(f"rotations must be ({T}, {M}, 3, 3), got {self.rotations.shape}")
        self.fps = float(self.fps)
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"fps must be positive, got {self.fps}")

    @property
    def num_frames(self) -> int:
        return self.positions.shape[0]

    @property
    def num_markers(self) -> int:
        return self.positions.shape[1]

    def missing(self) -> np.ndarray:
        """(T, M) bool: samples whose position (or, if any, orientation) is missing."""
        miss = ~np.isfinite(self.positions).all(-1)
        if self.rotations is not None:
            miss |= ~np.isfinite(self.rotations).all((-1, -2))
        return miss

    def select(self, names: list[str]) -> Recording:
        """The recording with its markers in the order of `names` (all must be present)."""
        absent = [n for n in names if n not in self.names]
        if absent:
            raise KeyError(f"recording has no marker(s) {absent}")
        idx = [self.names.index(n) for n in names]
        rot = None if self.rotations is None else self.rotations[:, idx]
        return Recording(self.positions[:, idx], rot, list(names), self.fps)

    def resample(self, fps: float) -> Recording:
        """The recording at `fps` over the same time span: positions interpolated linearly and
        orientations along the geodesic (slerp) between the two bracketing frames; a new frame
        is missing where either bracketing sample is."""
        fps = float(fps)
        T = self.num_frames
        if abs(fps - self.fps) <= 1e-9 * self.fps or T < 2:
            return self
        n = int(math.floor((T - 1) * fps / self.fps + 1e-9)) + 1
        src = np.arange(n) * (self.fps / fps)  # new frames in old-frame units
        i0 = np.minimum(np.floor(src + 1e-9).astype(int), T - 2)
        a = (src - i0)[:, None, None]  # (n, 1, 1) in [0, 1]
        p0, p1 = self.positions[i0], self.positions[i0 + 1]
        pos = (1 - a) * p0 + a * p1
        rot = None
        if self.rotations is not None:
            r0, r1 = self.rotations[i0], self.rotations[i0 + 1]
            ok = np.isfinite(r0).all((-1, -2)) & np.isfinite(r1).all((-1, -2))
            rot = np.full_like(r0, np.nan)
            if ok.any():
                g0, g1 = Rotation.from_matrix(r0[ok]), Rotation.from_matrix(r1[ok])
                w = np.broadcast_to(a[..., 0], ok.shape)[ok]
                step = Rotation.from_rotvec((g0.inv() * g1).as_rotvec() * w[:, None])
                rot[ok] = (g0 * step).as_matrix()
        return Recording(pos, rot, list(self.names), fps)


# -- conversions ---------------------------------------------------------------------------


def quaternions_to_rotations(quat: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions w, x, y, z (NaN rows allowed) -> (..., 3, 3), NaN kept."""
    flat = quat.reshape(-1, 4)
    out = np.full((flat.shape[0], 3, 3), np.nan)
    ok = np.isfinite(flat).all(-1)
    if ok.any():
        out[ok] = Rotation.from_quat(flat[ok][:, [1, 2, 3, 0]]).as_matrix()
    return out.reshape(*quat.shape[:-1], 3, 3)


def rotations_to_quaternions(rot: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations (NaN allowed) -> (..., 4) quaternions w, x, y, z with w >= 0."""
    flat = rot.reshape(-1, 3, 3)
    out = np.full((flat.shape[0], 4), np.nan)
    ok = np.isfinite(flat).all((-1, -2))
    if ok.any():
        xyzw = Rotation.from_matrix(flat[ok]).as_quat()
        wxyz = xyzw[:, [3, 0, 1, 2]]
        out[ok] = wxyz * np.where(wxyz[:, :1] < 0, -1.0, 1.0)  # one of the two signs, stably
    return out.reshape(*rot.shape[:-2], 4)


def unit_scale(units: object, where: str) -> float:
    """Metres per unit of `units` (m, cm, mm), or ValueError naming `where`."""
    u = str(units).strip().lower()
    if u not in UNITS:
        raise ValueError(f"{where}: unknown units {units!r} (use one of {list(UNITS)})")
    return UNITS[u]


def check_unit_quaternions(quat: np.ndarray, names: list[str], where) -> None:
    """ValueError (at `where(t, m)`) unless every finite (T, M, 4) quaternion has norm 1."""
    norm = np.linalg.norm(quat, axis=-1)
    bad = np.isfinite(norm) & (np.abs(norm - 1) > QUAT_TOL)
    if bad.any():
        t, m = np.argwhere(bad)[0]
        raise ValueError(
            f"{where(t, m)}: quaternion has norm {norm[t, m]:.6g}, not 1 "
            f"(within {QUAT_TOL:g}); give w, x, y, z of a unit quaternion"
        )


def normalised(quat: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions scaled to norm 1."""
    return quat / np.linalg.norm(quat, axis=-1, keepdims=True)
