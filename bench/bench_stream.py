"""Streaming latency (issue 5): `StreamingReconstructor.step`, one frame at a time on one CPU
thread, with the tables' prior on held-out walking clips (bench/heldout.py), sparse6, GN
(`recon=gn`) and L-BFGS (`recon=lbfgs`), beside the off-line GN solver's per-frame time on the
same clips and the paper's 23 ms. Every clip is streamed once per solver (a fresh stream per
clip: its subject's skeleton, a cold first frame); median, p95 and max over the warm frames of
that single pass. Target (issue 23): GN median <= 1.0 ms, p95 <= 2.0 ms per frame on a quiet
host, i.e. at most ~1,000 / 2,000 tiny-op costs (bench.common.tiny_op_us, measured in the same
run) on any host. Each figure stands beside the previous round's (PREVIOUS_MS, commit 1d91341,
this 2-core Xeon, one thread: issue 23's brief), the paper's 23 ms, and the target; the solver
before the first rewrite through its committed figures (BEFORE_MS), and its poses through a
file: `--save-poses F` writes this run's GN poses, `--reference F` prints the max rotation-
entry difference from a file written by another commit.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from bench.common import machine, row, tiny_op_us, units_row
from bench.heldout import (
    FRAMES,
    N_CLIPS,
    PAPER_MS,
    HeldOut,
    held_out,
    pct,
    single_pass,
)
from motionprior.recon.reconstructor import Reconstructor
from motionprior.recon.stream import StreamingReconstructor

#: stream GN median / p95 (ms) before the rewrite (commit db77ab5, this 2-core Xeon, one thread:
#: issue 14's brief); targets
BEFORE_MS = {"median": 5.6, "p95": 9.1}
#: the previous round (commit 1d91341, same machine and settings: issue 23's brief)
PREVIOUS_MS = {"median": 2.61, "p95": 5.54, "max": 16.6}
TARGET_MS = {"median": 1.0, "p95": 2.0}
#: the same targets in tiny-op units (1 ms at ~1 us per tiny op on the quiet host)
TARGET_UNITS = {"median": 1_000.0, "p95": 2_000.0}


def stream_pass(h: HeldOut, rec: Reconstructor) -> tuple[np.ndarray, np.ndarray, list]:
    """(warm latencies ms, cold latencies ms, per-clip (F, J, 3, 3) poses) of one pass."""
    warm, cold, poses = [], [], []
    for m, (pos, rot) in zip(h.clips, h.markers, strict=True):
        stream = StreamingReconstructor(rec, m.skeleton)
        frames = [stream.step(pos[t], rot[t]) for t in range(len(pos))]
        cold.append(frames[0].latency_s * 1e3)
        warm.extend(f.latency_s * 1e3 for f in frames[1:])
        poses.append(np.stack([f.local_rotations for f in frames]))
    return np.array(warm), np.array(cold), poses


def main(
    n_clips: int = N_CLIPS,
    frames: int = FRAMES,
    save_poses: str | None = None,
    reference: str | None = None,
) -> None:
    torch.set_num_threads(1)
    h = held_out(n_clips, frames)
    print(f"  {h.describe()}")
    recs = {k: h.reconstructor(k) for k in ("gn", "lbfgs")}
    warmup = StreamingReconstructor(recs["gn"], h.clips[0].skeleton)
    for t in range(10):  # warm-up (allocations, first calls): not measured
        warmup.step(h.markers[0][0][t], h.markers[0][1][t])
    lat, cold, poses = {}, {}, {}
    for k, r in recs.items():
        lat[k], cold[k], poses[k] = stream_pass(h, r)
    offline = single_pass(h, recs["gn"])
    s = {k: pct(v) for k, v in lat.items()}
    off = pct(offline.warm_ms)
    n = f"{lat['gn'].size} warm frames, 1 pass"
    for stat in ("median", "p95", "max"):
        print(row(f"stream GN {stat} ({n})", s["gn"][stat], off[stat], "ms", "offline GN"))
    print(row(f"stream GN median ({n})", s["gn"]["median"], PAPER_MS, "ms", "paper"))
    op_us = tiny_op_us()  # the host's speed now, beside the latencies it divides
    for stat in ("median", "p95"):
        label = f"stream GN {stat} ({n})"
        print(row(label, s["gn"][stat], BEFORE_MS[stat], "ms", "before (db77ab5)"))
        print(row(label, s["gn"][stat], PREVIOUS_MS[stat], "ms", "previous (1d91341)"))
        print(row(label, s["gn"][stat], TARGET_MS[stat], "ms", "target"))
        print(units_row(label, s["gn"][stat], op_us, TARGET_UNITS[stat]))
    for stat in ("median", "p95", "max"):
        label = f"stream L-BFGS {stat} ({n})"
        print(row(label, s["lbfgs"][stat], s["gn"][stat], "ms", "stream GN"))
    c = {k: pct(v) for k, v in cold.items()}
    label = f"stream cold first frame, median of {len(h.clips)} clips"
    print(row(label, c["gn"]["median"], c["lbfgs"]["median"], "ms", "L-BFGS"))
    # the stream is the off-line loop fed one frame at a time: the same poses
    diff = max(
        float(np.abs(p - o.local_rotations[0].numpy()).max())
        for p, o in zip(poses["gn"], offline.outs, strict=True)
    )
    print(f"  {'max |stream - offline| rotation entry (GN)':<50s} {diff:>12.1e}")
    gn_poses = np.stack(poses["gn"])  # (clips, frames, J, 3, 3)
    if save_poses:
        np.save(save_poses, gn_poses)
    if reference:
        ref = np.load(reference)
        d = float(np.abs(gn_poses - ref).max())
        print(f"  {'max |stream GN - reference| rotation entry':<50s} {d:>12.1e}   ({reference})")
    print(
        "  target: stream GN median <= 1.0 ms, p95 <= 2.0 ms per frame on one thread, quiet host"
        " (issue 23); paper 23 ms"
    )


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--clips", type=int, default=N_CLIPS, help="held-out clips (default 16)")
    p.add_argument("--frames", type=int, default=FRAMES, help="frames per clip at 120 Hz")
    p.add_argument("--save-poses", help="write this run's GN stream poses (.npy)")
    p.add_argument("--reference", help="GN stream poses of another commit (.npy) to compare")
    a = p.parse_args()
    print(f"machine: {machine()}")
    main(a.clips, a.frames, a.save_poses, a.reference)
