"""Streaming latency (issue 5): `StreamingReconstructor.step` one frame at a time on one CPU
thread with sparse6, K=50, d=5 (bench_recon's prior and clip), GN and L-BFGS, beside the
per-frame time of the off-line solver on the same clip. Target: GN median <= 5 ms per frame.

The machine may be running other jobs: the clip is streamed `REPEAT` times per solver,
alternating, and a frame's latency is its fastest.
"""

from __future__ import annotations

import numpy as np
import torch

from bench.bench_gn import gn_settings, with_solver
from bench.bench_recon import PAPER_MS, setup
from bench.common import row
from motionprior.markers import synthesize_markers
from motionprior.reconstruct import sequences_from_markers
from motionprior.stream import StreamingReconstructor

REPEAT = 3
FRAMES = 240


def stream_latencies(stream: StreamingReconstructor, pos: np.ndarray, rot: np.ndarray):
    """(F-1,) per-frame latencies in ms after the cold first frame, and the (F, J, 3, 3) poses."""
    stream.reset()
    frames = [stream.step(pos[t], rot[t]) for t in range(len(pos))]
    ms = np.array([f.latency_s for f in frames[1:]]) * 1000
    return ms, np.stack([f.local_rotations for f in frames])


def main() -> None:
    torch.set_num_threads(1)
    lbfgs, ref, ms, _ = setup()
    gn = with_solver(lbfgs, **gn_settings())
    clip = ref.slice(0, FRAMES)
    pos, rot = synthesize_markers(clip, ms)
    print(f"  clip {ref.name.split('/')[-1]} ({FRAMES} frames), sparse6, one thread")
    lat: dict[str, list[np.ndarray]] = {"gn": [], "lbfgs": [], "gn offline": []}
    poses = {}
    streams = {
        k: StreamingReconstructor(r, clip.skeleton) for k, r in (("gn", gn), ("lbfgs", lbfgs))
    }
    one = sequences_from_markers([clip.skeleton], [pos], [rot])
    for _ in range(REPEAT):
        for key, stream in streams.items():
            t, poses[key] = stream_latencies(stream, pos, rot)
            lat[key].append(t)
        offline = gn.reconstruct(one)
        lat["gn offline"].append(offline.frame_seconds[1:] * 1000)
    best = {k: np.min(np.stack(v), axis=0) for k, v in lat.items()}
    med = {k: float(np.median(v)) for k, v in best.items()}
    p95 = {k: float(np.percentile(v, 95)) for k, v in best.items()}
    print(row("stream GN, median (ms/frame)", med["gn"], med["gn offline"], "ms", "offline GN"))
    print(row("stream GN, p95 (ms/frame)", p95["gn"], p95["gn offline"], "ms", "offline GN"))
    print(row("stream GN, median (ms/frame)", med["gn"], PAPER_MS, "ms", "paper"))
    print(row("stream L-BFGS, median (ms/frame)", med["lbfgs"], med["gn"], "ms", "stream GN"))
    print(row("stream L-BFGS, p95 (ms/frame)", p95["lbfgs"], p95["gn"], "ms", "stream GN"))
    # the stream is the offline loop fed one frame at a time: the same poses
    off = offline.local_rotations[0].detach().cpu().numpy()
    diff = np.abs(poses["gn"] - off).max()
    print(f"  {'max |stream - offline| rotation entry (GN)':<44s} {diff:>14.1e}")
    print("  target: stream GN median <= 5 ms/frame on one thread (issue 5)")


if __name__ == "__main__":
    main()
