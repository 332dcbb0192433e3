"""examples/replay_stream.py's live loop: the cold frame off the clock, frames dropped while
behind, each frame's budget cut to what fits before the next one. A stand-in solver whose
time per iteration is known runs on an injected clock (no sleeping, no wall clock), so the
schedule is what is tested, bit for bit the same on any machine and load."""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("replay_stream", REPO / "examples/replay_stream.py")
replay_stream = importlib.util.module_from_spec(spec)
spec.loader.exec_module(replay_stream)


class VirtualClock:
    """Stands in for the `time` module: perf_counter() reads virtual seconds (each read costs
    1 us, so a busy-wait ends), sleep(dt) advances it; nothing waits for real."""

    def __init__(self) -> None:
        self.now = 0.0

    def perf_counter(self) -> float:
        self.now += 1e-6
        return self.now

    def sleep(self, dt: float) -> None:
        self.now += max(0.0, dt)


@pytest.fixture
def clock(monkeypatch) -> VirtualClock:
    c = VirtualClock()
    monkeypatch.setattr(replay_stream, "time", c)
    return c


@dataclass
class Frame:
    local_rotations: np.ndarray
    root_position: np.ndarray
    latency_s: float
    n_iter: int


class FakeStream:
    """Frame k costs `cost(k)` virtual seconds per iteration and uses its whole budget."""

    def __init__(self, clock: VirtualClock, cost, max_iter: int = 4):
        self.clock, self.cost, self.max_iter, self.k, self.budgets = clock, cost, max_iter, 0, []

    def step(self, positions, rotations=None) -> Frame:
        t0 = self.clock.perf_counter()
        n = self.max_iter
        self.budgets.append(n)
        self.clock.sleep(self.cost(self.k) * n)
        self.k += 1
        root = np.asarray(positions, dtype=float)[0]
        return Frame(np.eye(3)[None].repeat(2, 0), root, self.clock.perf_counter() - t0, n)


def test_slow_start_drops_frames_and_then_keeps_up(clock):
    fps, T = 50.0, 80  # 20 ms a frame, 1.6 s
    # the cold frame is slow (0.2 s), frames 1-5 take 3 intervals, then 2 ms an iteration
    stream = FakeStream(clock, lambda k: 0.05 if k == 0 else (0.015 if k <= 5 else 0.002))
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


def test_without_dropping_every_frame_is_solved_and_lag_builds_up(clock):
    fps, T = 50.0, 30
    stream = FakeStream(clock, lambda k: 0.01)  # 4 iterations x 10 ms: two frame intervals a frame
    pos = np.zeros((T, 6, 3))
    r = replay_stream.replay(stream, pos, None, fps, drop=False)
    assert not r.dropped.any() and set(stream.budgets) == {4}
    # 40 ms a frame against 20 ms intervals: 20 ms further behind every frame
    np.testing.assert_allclose(np.diff(r.lag[1:]), 0.02, atol=1e-4)
    assert replay_stream.report(r, fps)["late"] == T - 1


def test_a_solver_that_keeps_up_is_never_late_or_dropped(clock):
    """2 ms an iteration x 4 against 20 ms intervals: every warm frame on time, the same
    schedule twice (the clock is virtual: the replay is deterministic)."""
    fps, T = 50.0, 60
    pos = np.arange(T, dtype=float)[:, None, None].repeat(6, 1).repeat(3, 2)
    runs = []
    for _ in range(2):
        clock.now = 0.0
        r = replay_stream.replay(FakeStream(clock, lambda k: 0.002), pos, None, fps)
        n = replay_stream.report(r, fps)
        assert n["late"] == 0 and n["dropped"] == 0, n
        runs.append(r.lag)
    np.testing.assert_array_equal(runs[0], runs[1])
