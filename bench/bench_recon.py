"""Reconstruction speed of the tables' solver (conf/recon/gn.yaml, as experiment=paper runs it)
with the tables' prior (bench/heldout.py) on held-out walking clips, sparse6, one thread,
beside the paper's 23 ms / 42 fps (sec. 5.1, an i7 at 2.2 GHz).

- latency: every held-out clip reconstructed once, one sequence at a time; median, p95 and
  max over all warm frames of that single pass, and the clips' cold first frames apart
  (multi-start, first_max_iter);
- throughput: the same pass as frames/s (cold frames included), and all held-out clips in one
  batch, cold first frame included, beside its warm-only figure.

GN against L-BFGS on the same clips: bench_gn.py.
"""

from __future__ import annotations

import torch

from bench.common import machine, row, tiny_op_us, units_row
from bench.heldout import (
    FRAMES,
    N_CLIPS,
    PAPER_FPS,
    PAPER_MS,
    batched,
    held_out,
    pct,
    single_pass,
    size_args,
)


def main(n_clips: int = N_CLIPS, frames: int = FRAMES) -> None:
    torch.set_num_threads(1)  # small per-frame problems: one thread avoids scheduling stalls
    h = held_out(n_clips, frames)
    print(f"  {h.describe()}")
    rec = h.reconstructor("gn")
    print("  solver: recon=gn (conf/recon/gn.yaml), 1 thread")
    one = single_pass(h, rec)
    warm, cold = pct(one.warm_ms), pct(one.cold_ms)
    n, c = f"{one.warm_ms.size} warm frames, 1 pass", f"{one.cold_ms.size} clips"
    for stat in ("median", "p95", "max"):
        print(row(f"latency {stat} ({n})", warm[stat], PAPER_MS, "ms", "paper"))
    op_us = tiny_op_us()  # the host's speed now: the latencies in units of one tiny op
    for stat in ("median", "p95"):
        print(units_row(f"latency {stat} ({n})", warm[stat], op_us))
    for stat in ("median", "max"):
        print(row(f"cold first frame, {stat} of {c}", cold[stat], PAPER_MS, "ms", "paper"))
    print(row("1 sequence, fps (cold frames included)", one.fps, PAPER_FPS, "fps", "paper"))
    b = batched(h, rec)
    B = len(h.clips)
    print(row(f"{B} clips batched, fps (cold frame included)", b.fps, PAPER_FPS, "fps", "paper"))
    print(row(f"{B} clips batched, fps (warm frames only)", b.warm_fps, b.fps, "fps", "with cold"))
    it = torch.cat([o.iterations[0, 1:].float() for o in one.outs])
    print(f"  mean GN iterations per warm frame: {it.mean():.2f}")


if __name__ == "__main__":
    print(f"machine: {machine()}")
    main(**size_args(__doc__))
