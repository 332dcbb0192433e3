"""examples/replay_stream.py's live loop: the cold frame off the clock, frames dropped while
behind, each frame's budget cut to what fits before the next one (a stand-in solver whose
time per iteration is known, so the schedule is what is tested, not this machine's speed)."""

from __future__ import annotations

import importlib.util
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("replay_stream", REPO / "examples/replay_stream.py")
replay_stream = importlib.util.module_from_spec(spec)
spec.loader.exec_module(replay_stream)


@dataclass
class Frame:
    local_rotations: np.ndarray
    root_position: np.ndarray
    latency_s: float
    n_iter: int


class FakeStream:
    """Frame k costs `cost(k)` seconds per iteration and uses its whole budget."""

    def __init__(self, cost, max_iter: int = 4):
        self.cost, self.max_iter, self.k, self.budgets = cost, max_iter, 0, []

    def step(self, positions, rotations=None) -> Frame:
        t0 = time.perf_counter()
        n = self.max_iter
        self.budgets.append(n)
        time.sleep(self.cost(self.k) * n)
        self.k += 1
        root = np.asarray(positions, dtype=float)[0]
        return Frame(np.eye(3)[None].repeat(2, 0), root, time.perf_counter() - t0, n)


def test_slow_start_drops_frames_and_then_keeps_up():
    fps, T = 50.0, 80  # 20 ms a frame, 1.6 s
    # the cold frame is slow (0.2 s), frames 1-5 take 3 intervals, then 2 ms an iteration
    stream = FakeStream(lambda k: 0.05 if k == 0 else (0.015 if k <= 5 else 0.002))
    pos = np.arange(T, dtype=float)[:, None, None].repeat(6, 1).repeat(3, 2)
    r = replay_stream.replay(stream, pos, None, fps)
    n = replay_stream.report(r, fps)
    assert n["dropped"] > 0 and n["dropped_after_warmup"] == 0, n
    assert n["late_after_warmup"] == 0, (n, r.lag)
    assert not r.dropped[0] and r.lag.size == T
    # a dropped frame holds the last solved pose; a solved one is its own
    solved = np.flatnonzero(~r.dropped)
    for k in np.flatnonzero(r.dropped):
        last = solved[solved < k].max()
        assert r.root[k, 0] == last
    assert all(r.root[k, 0] == k for k in solved)
    # the budget of the slow frames was cut below the configured 4 iterations
    assert min(stream.budgets[1:6]) < 4 and stream.max_iter == 4


def test_without_dropping_every_frame_is_solved_and_lag_builds_up():
    fps, T = 50.0, 30
    stream = FakeStream(lambda k: 0.01)  # 4 iterations x 10 ms: two frame intervals a frame
    pos = np.zeros((T, 6, 3))
    r = replay_stream.replay(stream, pos, None, fps, drop=False)
    assert not r.dropped.any() and set(stream.budgets) == {4}
    assert r.lag[-1] > r.lag[2] + 0.3  # falls further behind every frame
    assert replay_stream.report(r, fps)["late"] == T - 1
