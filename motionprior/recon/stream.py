"""Streaming reconstruction: one marker frame in, one full-body pose out, with bounded latency.

    rec = Reconstructor(featurizer, prior, markerset, skeleton, ReconConfig())
    stream = StreamingReconstructor(rec, skeleton, max_iter=8)
    for positions, rotations in sensor:          # (M, 3) metres, (M, 3, 3) or None; NaN = missing
        frame = stream.step(positions, rotations)
        frame.local_rotations, frame.root_position, frame.latency_s

Each frame minimises the same energy as the offline `Reconstructor.reconstruct` (E_lik of the
markers it has + E_prior of the window of the new pose and the m previous ones), warm-started
from the previous solution: the stream *is* the offline loop fed one frame at a time, so over a
clip it gives the offline poses. The latency of a frame is bounded by its iteration budget:
`max_iter` (when given) caps every frame's solver iterations, overriding the config's
`max_iter` and `first_max_iter`; `first_max_iter` lets the cold first frame take longer.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch
from tqdm.auto import tqdm

from motionprior.data.skeleton import Skeleton
from motionprior.recon.reconstructor import FrameSolver, Reconstructor


@dataclass
class StreamFrame:
    """One reconstructed frame.

    local_rotations: (J, 3, 3) canonical local joint rotations.
    root_position:   (3,) root (pelvis) position, metres.
    latency_s:       wall time of `step`, from receiving the markers to returning the pose.
    n_iter:          solver iterations this frame used.
    energy:          the frame's final energy (E_lik + E_prior).
    frame:           index of the frame since the last reset (0 = cold start).
    recovered, lost: the recovery re-solved this frame (and its result was kept); the health
                   signal (recon.recovery) said lost before any recovery.
    """

    local_rotations: np.ndarray
    root_position: np.ndarray
    latency_s: float
    n_iter: int
    energy: float
    frame: int
    recovered: bool = False  # the health signal said lost and a recovery re-solve won
    lost: bool = False  # the health signal said lost (recon.recovery)


class StreamingReconstructor:
    """Frame-by-frame MAP reconstruction of one subject (see module docstring).

    reconstructor: the Reconstructor (featurizer, prior, markerset, solver config).
    skeleton:      the subject's canonical skeleton (its bone lengths).
    max_iter:      per-frame iteration budget for every frame (None: the config's max_iter,
                   and first_max_iter for the first frame).
    first_max_iter: budget of the first (cold) frame after a reset (None: `max_iter` if given,
                   else the config's first_max_iter).
    """

    def __init__(
        self,
        reconstructor: Reconstructor,
        skeleton: Skeleton,
        max_iter: int | None = None,
        first_max_iter: int | None = None,
    ):
        for name, v in (("max_iter", max_iter), ("first_max_iter", first_max_iter)):
            if v is not None and int(v) < 1:
                raise ValueError(f"{name} must be a positive number of iterations, got {v}")
        J = reconstructor.featurizer.num_joints
        if skeleton.num_joints != J:
            raise ValueError(
                f"skeleton has {skeleton.num_joints} joints; the reconstructor's body has {J}"
            )
        self.reconstructor = reconstructor
        self.skeleton = skeleton
        cfg = reconstructor.config
        self.max_iter = int(max_iter) if max_iter is not None else cfg.max_iter
        if first_max_iter is not None:
            self.first_max_iter = int(first_max_iter)
        else:
            self.first_max_iter = int(max_iter) if max_iter is not None else cfg.first_max_iter
        self.num_markers = len(reconstructor.markerset)
        self._solver: FrameSolver = reconstructor.start([skeleton])
        self.recovered_frames: list[int] = []  # frames (since construction) a recovery re-solved
        self.lost_frames = 0
        self._seen = 0
        self.reset()

    @property
    def frame(self) -> int:
        """Frames solved since the last reset."""
        return self._solver.t

    def reset(self) -> None:
        """Forget the warm start and the pose history: the next frame starts cold."""
        self._solver.reset()

    def step(self, positions: np.ndarray, rotations: np.ndarray | None = None) -> StreamFrame:
        """Solve the next frame from positions (M, 3) metres and rotations (M, 3, 3) or None.

        A marker with a NaN position (or orientation) is missing this frame and drops out of
        the likelihood; with every marker missing the pose follows the prior's prediction.
        """
        t0 = time.perf_counter()
        pos = torch.as_tensor(np.asarray(positions, dtype=np.float64))
        if pos.shape != (self.num_markers, 3):
            raise ValueError(f"positions must be ({self.num_markers}, 3), got {tuple(pos.shape)}")
        rot = None
        if rotations is not None:
            rot = torch.as_tensor(np.asarray(rotations, dtype=np.float64))
            if rot.shape != (self.num_markers, 3, 3):
                raise ValueError(
                    f"rotations must be ({self.num_markers}, 3, 3), got {tuple(rot.shape)}"
                )
            rot = rot[None]
        solver = self._solver
        # the budget of this frame: FrameSolver picks first_max_iter after a reset, max_iter after
        solver.max_iter_next = self.first_max_iter if solver.t == 0 else self.max_iter
        with torch.enable_grad():  # L-BFGS needs gradients even if the caller is in no_grad
            res = solver.step(pos[None], rot)
        local = res.local_rotations[0].detach().cpu().numpy()
        root = res.q[0, :3].detach().cpu().numpy()
        recovered, lost = bool(res.recovered[0]), bool(res.lost[0])
        if recovered:
            self.recovered_frames.append(self._seen)
        self.lost_frames += lost
        self._seen += 1
        return StreamFrame(
            local,
            root,
            time.perf_counter() - t0,
            int(res.n_iter[0]),
            float(res.energy[0]),
            solver.t - 1,
            recovered,
            lost,
        )

    def summary(self) -> dict:
        """What the health signal saw over the frames streamed so far: frames, lost_frames
        (said lost), recovered_frames (re-solved, with the recovery's result kept) and their
        indices."""
        return {
            "frames": self._seen,
            "lost_frames": self.lost_frames,
            "recovered_frames": len(self.recovered_frames),
            "recovered_at": list(self.recovered_frames),
        }

    def __repr__(self) -> str:
        cfg = self.reconstructor.config
        return (
            f"StreamingReconstructor(markers={self.num_markers}, solver={cfg.solver!r}, "
            f"max_iter={self.max_iter}, first_max_iter={self.first_max_iter}, frame={self.frame})"
        )


def latency_summary(latencies_s: np.ndarray, fps: float) -> dict:
    """Median, 95th percentile and max latency (ms) of (F,) frame latencies in seconds.

    keeps_up: the p95 latency is within the frame interval 1 / fps, so a live stream falls
    behind only on rare slow frames and catches up on the next ones.
    """
    lat = np.asarray(latencies_s, dtype=np.float64)
    if lat.size == 0:
        raise ValueError("latency_summary needs at least one frame")
    budget = 1.0 / fps
    return {
        "frames": int(lat.size),
        "median_ms": float(np.median(lat) * 1e3),
        "p95_ms": float(np.percentile(lat, 95) * 1e3),
        "max_ms": float(lat.max() * 1e3),
        "budget_ms": budget * 1e3,
        "over_budget_frames": int((lat > budget).sum()),
        "keeps_up": bool(np.percentile(lat, 95) <= budget),
    }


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
