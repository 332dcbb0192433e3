"""An interactive 3D view with rerun (rerun.io; the optional extra `motionprior[view]`).

    motionprior-view reference.bvh reconstruction.bvh --rerun view.rrd   # a file (headless)
    motionprior-view reference.bvh reconstruction.bvh --rerun            # a viewer window
    rerun view.rrd                                                       # open the file later

Entities, on the timelines `frame` (sequence) and `time` (seconds): `world/<label>/joints`
(Points3D) and `world/<label>/bones` (LineStrips3D) per motion, `world/markers` (Points3D,
missing samples left out), and with two motions the second's per-joint position error
against the first, `error/mean_cm` and `error/joints/<joint>` (Scalars), its joints coloured
by that error. The world is the canonical one: metres, Y up.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from motionprior.data.motion import Motion
from motionprior.viz.compare import joint_positions

#: a colour per motion (reference grey-blue, reconstruction orange, then others)
COLORS = [(90, 140, 220), (240, 140, 40), (80, 190, 110), (200, 80, 200)]
MARKER_COLOR = (230, 40, 40)


def available() -> bool:
    """Whether rerun-sdk is installed (`pip install motionprior[view]`)."""
    try:
        import rerun  # noqa: F401
    except ImportError:
        return False
    return True


def open_stream(target: str | os.PathLike | None, app: str = "motionprior"):
    """A rerun RecordingStream saving to the .rrd file `target`, or (None / "") spawning a
    viewer. ImportError with the install line when rerun-sdk is missing."""
    try:
        import rerun as rr
    except ImportError:
        raise ImportError(
            "--rerun needs rerun-sdk: pip install 'motionprior[view]' (or rerun-sdk)"
        ) from None
    rec = rr.RecordingStream(app)
    if target:
        rec.save(os.fspath(target))
    else:
        rec.spawn()
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
    return rec


def _bones(skeleton) -> list[tuple[int, int]]:
    return [(p, j) for j, p in enumerate(skeleton.parents) if p >= 0]


def _error_colors(err: np.ndarray, top: float) -> np.ndarray:
    """(J,) cm -> (J, 3) uint8, green (0) to red (>= top); grey where NaN."""
    x = np.clip(np.nan_to_num(err, nan=0.0) / top, 0.0, 1.0)[:, None]
    rgb = (1 - x) * np.array([60, 200, 80]) + x * np.array([230, 40, 40])
    rgb[~np.isfinite(err)] = (150, 150, 150)
    return rgb.astype(np.uint8)


def log_pose(
    rec, label: str, positions: np.ndarray, bones: list[tuple[int, int]], color, colors=None
) -> None:
    """One motion's pose: joints (J, 3) and its bones, under world/<label>/."""
    import rerun as rr

    joint_colors = color if colors is None else colors
    rec.log(f"world/{label}/joints", rr.Points3D(positions, radii=0.02, colors=joint_colors))
    strips = [positions[[p, j]] for p, j in bones]
    rec.log(f"world/{label}/bones", rr.LineStrips3D(strips, radii=0.008, colors=color))


def log_markers(rec, markers: np.ndarray) -> None:
    """(M, 3) marker positions (NaN rows, missing samples, left out)."""
    import rerun as rr

    present = np.isfinite(markers).all(-1)
    rec.log("world/markers", rr.Points3D(markers[present], radii=0.025, colors=MARKER_COLOR))


def log_motions(
    rec,
    motions: Sequence[Motion],
    labels: Sequence[str] | None = None,
    errors: np.ndarray | None = None,
    markers: np.ndarray | None = None,
    error_max: float = 25.0,
) -> list[str]:
    """Log motions frame by frame (the first motion's frames and rate) to `rec`.

    errors: (T, J) cm of the second motion's joints against the first (NaN: unmatched);
    markers: (T, M, 3) metres, NaN where missing. Returns the entity paths logged."""
    import rerun as rr

    labels = list(labels or [m.name or f"motion{i}" for i, m in enumerate(motions)])
    labels = [lb.replace("/", "_").replace(" ", "_") for lb in labels]
    positions = [joint_positions(m) for m in motions]
    bones = [_bones(m.skeleton) for m in motions]
    T, fps = positions[0].shape[0], motions[0].fps
    names = list(motions[1].skeleton.joint_names) if errors is not None else []
    for t in range(T):
        rec.set_time("frame", sequence=t)
        rec.set_time("time", duration=t / fps)
        for i, (pos, label) in enumerate(zip(positions, labels, strict=True)):
            if t >= len(pos):
                continue
            colors = None
            if i == 1 and errors is not None and t < len(errors):
                colors = _error_colors(errors[t], error_max)
            log_pose(rec, label, pos[t], bones[i], COLORS[i % len(COLORS)], colors)
        if markers is not None and t < len(markers):
            log_markers(rec, markers[t])
        if errors is not None and t < len(errors):
            e = errors[t]
            if np.isfinite(e).any():
                rec.log("error/mean_cm", rr.Scalars(float(np.nanmean(e))))
            for j, name in enumerate(names):
                if np.isfinite(e[j]):
                    rec.log(f"error/joints/{name}", rr.Scalars(float(e[j])))
    paths = [f"world/{lb}/{part}" for lb in labels for part in ("joints", "bones")]
    paths += ["world/markers"] if markers is not None else []
    paths += ["error/mean_cm"] if errors is not None else []
    return paths


class LiveView:
    """The live stream's view: each solved pose (and the markers it came from) as it is
    solved, on the `frame` timeline (motionprior-stream --rerun)."""

    def __init__(self, target: str | os.PathLike | None, skeleton):
        self.rec = open_stream(target, "motionprior-stream")
        self.bones = _bones(skeleton)

    def log(self, frame: int, joint_positions: np.ndarray, markers: np.ndarray | None) -> None:
        """joint_positions (J, 3), markers (M, 3) metres."""
        self.rec.set_time("frame", sequence=int(frame))
        log_pose(self.rec, "live", joint_positions, self.bones, COLORS[1])
        if markers is not None:
            log_markers(self.rec, markers)

    def close(self) -> None:
        self.rec.flush()
