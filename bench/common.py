"""Shared helpers for benchmarks: machine description, timing, ratio printing."""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import time
from collections.abc import Callable

import torch


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=False,
            cwd=repo,
        ).stdout.strip()
        dirty = subprocess.run(["git", "diff", "--quiet", "HEAD"], check=False, cwd=repo)
        if commit and dirty.returncode:
            commit += " + uncommitted changes"
    except OSError:
        commit = "?"
    load = os.getloadavg()[0]
    return (
        f"{cpu}, {os.cpu_count()} cores, torch {torch.__version__} "
        f"({torch.get_num_threads()} threads by default), commit {commit or '?'}, "
        f"{time.strftime('%Y-%m-%d %H:%M')}, 1-min load {load:.2f} (other jobs skew timings)"
    )


def timeit(fn: Callable[[], object], repeat: int = 5, warmup: int = 1) -> float:
    """Median wall-clock seconds of `fn()` over `repeat` runs after `warmup` runs."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def tiny_op_us(n: int = 2000, rounds: int = 15) -> float:
    """Median cost (microseconds) of one tiny tensor op (a 3x3 float64 add) on this thread, now.

    A streamed frame is dispatch-bound (thousands of such ops), so on a shared host its latency
    follows this cost: a latency divided by it ("tiny-op units") means the same on a busy host
    as on a quiet one. Measure it in the same run as the latency it divides."""
    a = torch.rand(3, 3, dtype=torch.float64)
    b = torch.rand(3, 3, dtype=torch.float64)
    per_op = []
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(n):
            torch.add(a, b)
        per_op.append((time.perf_counter() - t) / n * 1e6)
    return statistics.median(per_op)


def row(label: str, ours: float, peer: float | None, unit: str, peer_name: str = "peer") -> str:
    """One line: our figure, the peer's, and their ratio (ours / peer)."""
    if peer is None:
        return f"  {label:<50s} {ours:>12,.1f} {unit}"
    return (
        f"  {label:<50s} {ours:>12,.1f} {unit}   {peer_name}: {peer:>10,.1f} {unit}"
        f"   ratio {ours / peer:6.2f}x"
    )


def units_row(label: str, ms: float, op_us: float, target_units: float | None = None) -> str:
    """One line: a latency in tiny-op units (ms / the cost of one tiny op of the same run)."""
    units = ms * 1e3 / op_us
    line = f"  {label:<50s} {units:>12,.0f} tiny ops   ({ms:.2f} ms / {op_us:.2f} us per op)"
    if target_units is not None:
        line += f"   target <= {target_units:,.0f}"
    return line
