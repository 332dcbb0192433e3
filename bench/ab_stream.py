"""Streamed-frame time of this checkout against another commit, interleaved on the same machine.

    python -m bench.ab_stream --before db77ab5 [--clips 4] [--rounds 2]

On a shared machine a committed figure from another hour is no peer: this extracts the other
commit (`git archive`) into a temporary folder and runs the same measurement there and here in
alternating rounds, each in its own process on one thread: every frame of `--clips` held-out
clips streamed once (`StreamingReconstructor.step`, GN, bench/heldout.py's clips and prior; each
tree uses its own code for both), per warm frame the wall time and the process CPU time (less
sensitive to other processes than wall time). Prints medians and p95 per tree with the ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from bench.common import machine, row

REPO = Path(__file__).resolve().parents[1]

#: run in each tree (its own bench.heldout and motionprior): per warm frame wall and CPU seconds
CHILD = """
import json, sys, time
import torch
torch.set_num_threads(1)
from bench.heldout import held_out
from motionprior.recon.stream import StreamingReconstructor
h = held_out(16, 240)
rec = h.reconstructor("gn")
n = int(sys.argv[1])
warm = StreamingReconstructor(rec, h.clips[0].skeleton)
for t in range(10):
    warm.step(h.markers[0][0][t], h.markers[0][1][t])
wall, cpu = [], []
for b in range(n):
    pos, rot = h.markers[b]
    s = StreamingReconstructor(rec, h.clips[b].skeleton)
    for t in range(len(pos)):
        c0, w0 = time.process_time(), time.perf_counter()
        s.step(pos[t], rot[t])
        if t:
            wall.append(time.perf_counter() - w0)
            cpu.append(time.process_time() - c0)
print("RESULT " + json.dumps({"wall": wall, "cpu": cpu}))
"""


def measure(tree: Path, clips: int) -> dict[str, np.ndarray]:
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1"}
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(clips)],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    line = [x for x in out.stdout.splitlines() if x.startswith("RESULT ")]
    if out.returncode or not line:
        raise RuntimeError(f"measurement in {tree} failed:\n{out.stderr[-2000:]}")
    return {k: np.array(v) * 1e3 for k, v in json.loads(line[0][7:]).items()}


def main(before: str, clips: int, rounds: int) -> None:
    with tempfile.TemporaryDirectory(prefix="ab-stream-") as tmp:
        old = Path(tmp)
        archive = subprocess.run(
            ["git", "archive", before], cwd=REPO, capture_output=True, check=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(old)], input=archive, check=True)
        runs: dict[str, list[dict[str, np.ndarray]]] = {"before": [], "after": []}
        for _ in range(rounds):
            runs["before"].append(measure(old, clips))
            runs["after"].append(measure(REPO, clips))
    got = {
        k: {m: np.concatenate([r[m] for r in v]) for m in ("wall", "cpu")} for k, v in runs.items()
    }
    n = got["after"]["wall"].size
    print(f"  {clips} clips x {rounds} rounds, {n} warm frames per tree, one thread")
    for m in ("cpu", "wall"):
        for stat, f in (("median", np.median), ("p95", lambda x: np.percentile(x, 95))):
            a, b = float(f(got["after"][m])), float(f(got["before"][m]))
            print(row(f"stream GN {stat}, {m} time", a, b, "ms", f"before ({before})"))


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--before", required=True, help="the commit to compare with (e.g. db77ab5)")
    p.add_argument("--clips", type=int, default=4, help="held-out clips streamed per round")
    p.add_argument("--rounds", type=int, default=2, help="alternating rounds per tree")
    a = p.parse_args()
    print(f"machine: {machine()}")
    main(a.before, a.clips, a.rounds)
