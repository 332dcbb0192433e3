"""Replay a marker recording through the streaming reconstructor in real time; report latency.

    python examples/replay_stream.py take.csv --prior runs/priors/fa-walking-whole/prior.pt
    python examples/replay_stream.py take.npz --prior .../prior.pt --skeleton subject.bvh \
        --max-iter 8 --out take_stream.bvh

As a live capture would: the first frame is solved cold before the clock starts (like a
calibration pose: the subject stands still while the solver finds the body), then frame k
"arrives" (k - 1) / fps seconds later (the script sleeps until then) and is solved by
`StreamingReconstructor.step`, warm-started from the last solved frame. Two things keep a live
stream from stalling behind slow frames: each frame's iteration budget is cut to what fits
before the next frame arrives (from the measured time per iteration; at least one), and when
frames have piled up (the solve fell behind) the stream skips to the newest one, dropping the
ones in between (their pose is the last solved one in --out). `--no-drop` solves every frame
however late. Between frames the script busy-waits, as a live solver that owns its core would
(`--sleep` to yield the core: a thread that slept wakes where other jobs ran, and solves
slower). Reported: the solve latency over the warm frames, and late (a pose ready after
the next frame arrived) and dropped frames, overall and after the first second (the warm-up).
`--fast` solves every frame without sleeping ("kept up" then compares the p95 latency with the
frame interval). The solver is Gauss-Newton (`--recon gn`, conf/recon/gn.yaml) on one thread:
a frame is a small problem, more threads only contend. The prior is a saved one
(motionprior-fit: prior.pt with featurizer.json beside it); the markerset is the one whose
marker names the recording has.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import yaml

from motionprior.data.io.recording import Recording, read_recording
from motionprior.data.motion import Motion
from motionprior.data.paths import config_dir
from motionprior.errors import InputError
from motionprior.inputs import load_motion_file, read_markers
from motionprior.recon.markers import load_markerset
from motionprior.recon.reconstructor import ReconConfig, Reconstructor
from motionprior.recon.stream import StreamingReconstructor, latency_summary
from motionprior.recon.template import template_skeleton
from motionprior.reconstruct import load_saved_prior


def markerset_for(names: list[str], name: str | None):
    """The markerset `name`, or the one of conf/markerset/ with exactly these marker names."""
    if name:
        return load_markerset(name)
    for path in sorted((config_dir() / "markerset").glob("*.yaml")):
        try:
            ms = load_markerset(path.stem)
        except ValueError:  # a physical marker set (skin labels): not a solver markerset
            continue
        if set(ms.names) == set(names):
            return ms
    raise InputError(f"no markerset in {config_dir() / 'markerset'} has the markers {names}")


def recon_config(name: str, window: int) -> ReconConfig:
    """ReconConfig from conf/recon/<name>.yaml (as motionprior-reconstruct uses), with the
    prior's window."""
    path = config_dir() / "recon" / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in path.parent.glob("*.yaml"))
        raise InputError(f"no solver config {path} (known: {known})")
    values = yaml.safe_load(path.read_text()) or {}
    return ReconConfig(**{**values, "window": window})


def wait_until(t: float, spin: bool) -> None:
    """Wait until perf_counter() time `t`: busy (spin=True), as a live solver that owns its core
    does (a thread that slept wakes on a core other jobs had, and solves slower), or asleep."""
    if not spin:
        time.sleep(max(0.0, t - time.perf_counter()))
    while time.perf_counter() < t:
        pass


@dataclass
class Replay:
    """What a replay gives, per frame of the recording (T frames)."""

    local: np.ndarray  # (T, J, 3, 3) local rotations (a dropped frame: the last solved pose)
    root: np.ndarray  # (T, 3)
    latency: np.ndarray  # (T,) s, solve time (0 for a dropped frame)
    lag: np.ndarray  # (T,) s, pose ready - frame arrival (NaN for a dropped frame)
    iters: np.ndarray  # (T,) solver iterations (0 for a dropped frame)
    dropped: np.ndarray  # (T,) bool: skipped while the stream was behind


def replay(
    stream: StreamingReconstructor,
    positions: np.ndarray,
    rotations: np.ndarray | None,
    fps: float,
    realtime: bool = True,
    drop: bool = True,
    spin: bool = True,
) -> Replay:
    """Feed (T, M, 3) positions [(T, M, 3, 3) rotations] at `fps` (see the module docstring).

    Frame 0 is the cold start, solved before the clock starts; frame k >= 1 arrives
    (k - 1) / fps after. realtime=False: every frame is solved at once, none dropped.
    drop: skip to the newest arrived frame when behind, and cut each frame's iteration budget
    to the time left before the next frame arrives. spin: busy-wait for the next frame (else
    sleep).
    """
    T = positions.shape[0]
    interval = 1.0 / fps
    budget = stream.max_iter
    local, root = [None] * T, [None] * T
    latency, lag = np.zeros(T), np.full(T, np.nan)
    iters, dropped = np.zeros(T, dtype=np.int64), np.zeros(T, dtype=bool)
    # measured cost of a warm frame per iteration, its fixed part included (so conservative:
    # an exponential moving average of latency / iterations)
    per_iter: float | None = None

    def solve(k: int, arrival: float) -> None:
        nonlocal per_iter
        if drop and realtime and per_iter is not None:  # what fits before the next frame
            # 0.8: a margin for the jitter of a shared machine
            left = arrival + 0.8 * interval - time.perf_counter()
            stream.max_iter = int(np.clip(left // per_iter, 1, budget))
        f = stream.step(positions[k], None if rotations is None else rotations[k])
        lag[k] = time.perf_counter() - arrival
        latency[k], iters[k] = f.latency_s, f.n_iter
        local[k], root[k] = f.local_rotations, f.root_position
        if k > 0 and f.n_iter > 0:  # the cold frame says nothing about warm ones
            cost = f.latency_s / f.n_iter
            per_iter = cost if per_iter is None else 0.8 * per_iter + 0.2 * cost

    t0 = time.perf_counter()
    solve(0, t0)  # the cold frame, off the clock
    start = time.perf_counter()
    k = 1
    while k < T:
        arrival = start + (k - 1) * interval
        if realtime:
            wait = arrival - time.perf_counter()
            if wait > 0:
                wait_until(arrival, spin)
            elif drop:  # behind: jump to the newest frame that has arrived
                newest = min(T - 1, int((time.perf_counter() - start) / interval) + 1)
                if newest > k:
                    dropped[k:newest] = True
                    for j in range(k, newest):  # hold the last solved pose
                        local[j], root[j] = local[k - 1], root[k - 1]
                    k = newest
                    arrival = start + (k - 1) * interval
        else:
            arrival = time.perf_counter()
        solve(k, arrival)
        k += 1
    stream.max_iter = budget
    return Replay(np.stack(local), np.stack(root), latency, lag, iters, dropped)


def report(r: Replay, fps: float, warmup_s: float = 1.0) -> dict:
    """Late and dropped frames overall and after the first `warmup_s` seconds; a frame is late
    when its pose is ready after the next frame arrived."""
    interval = 1.0 / fps
    warm = np.arange(r.lag.size) >= max(1, int(round(warmup_s * fps)))
    solved = ~r.dropped
    solved[0] = False  # the cold frame is off the clock
    late = solved & (np.nan_to_num(r.lag, nan=0.0) > interval)
    return {
        "frames": int(r.lag.size - 1),
        "late": int(late.sum()),
        "dropped": int(r.dropped.sum()),
        "late_after_warmup": int((late & warm).sum()),
        "dropped_after_warmup": int((r.dropped & warm).sum()),
        "frames_after_warmup": int(warm.sum()),
    }


def _first(rec: Recording, seconds: float) -> tuple[np.ndarray, np.ndarray | None]:
    n = max(1, int(round(seconds * rec.fps)))
    return rec.positions[:n], None if rec.rotations is None else rec.rotations[:n]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", help="a .csv or .npz marker recording (data/io/recording.py)")
    ap.add_argument("--prior", required=True, help="a saved prior.pt (featurizer.json beside it)")
    ap.add_argument("--markerset", help="default: the one with the recording's marker names")
    ap.add_argument("--skeleton", help="a motion file of the subject (default: template body)")
    ap.add_argument("--max-iter", type=int, default=None, help="iteration budget per frame")
    ap.add_argument("--first-max-iter", type=int, default=None, help="budget of frame 0")
    ap.add_argument("--recon", default="gn", help="solver config conf/recon/<name>.yaml")
    ap.add_argument("--no-orientations", action="store_true", help="use positions only")
    ap.add_argument("--seconds", type=float, default=None, help="replay only the first seconds")
    ap.add_argument("--fast", action="store_true", help="do not sleep: solve as fast as possible")
    ap.add_argument(
        "--no-drop", action="store_true", help="solve every frame, however late (no skipping)"
    )
    ap.add_argument(
        "--sleep", action="store_true", help="sleep between frames (default: busy-wait, hot core)"
    )
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--out", help="also write the streamed reconstruction as BVH")
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        try:
            names = read_recording(args.recording).names
        except (ValueError, FileNotFoundError) as e:
            raise InputError(str(e)) from None
        ms = markerset_for(names, args.markerset)
        rec = read_markers(args.recording, ms)
        prior, feat, window, prior_fps = load_saved_prior(args.prior, what="--prior")
        if args.skeleton:
            skeleton = load_motion_file(args.skeleton, "--skeleton").canonical.skeleton
        else:
            skeleton, scale = template_skeleton(rec.positions, ms)
            print(f"template body scaled by {scale:.3f} to the markers (--skeleton for the real)")
        cfg = recon_config(args.recon, window)
    except InputError as e:
        print(f"replay_stream: error: {e}", file=sys.stderr)
        return 2
    if args.seconds:
        rec = Recording(*_first(rec, args.seconds), rec.names, rec.fps)
    rotations = None if args.no_orientations else rec.rotations
    reconstructor = Reconstructor(feat, prior, ms, skeleton, cfg)
    stream = StreamingReconstructor(reconstructor, skeleton, args.max_iter, args.first_max_iter)
    if prior_fps and abs(prior_fps - rec.fps) > 1e-6 * rec.fps:
        print(f"note: the recording is at {rec.fps:g} fps, the prior was fitted at {prior_fps:g}")
    print(
        f"replaying {rec.num_frames} frames at {rec.fps:g} fps ({rec.num_frames / rec.fps:.1f} s)"
        f" of {len(ms)} {ms.name} markers, {100 * rec.missing().mean():.1f}% missing; {stream}"
    )
    r = replay(
        stream, rec.positions, rotations, rec.fps, not args.fast, not args.no_drop, not args.sleep
    )
    solved = ~r.dropped
    solved[0] = False  # the cold frame
    s = latency_summary(r.latency[solved] if solved.any() else r.latency, rec.fps)
    print(
        f"latency: median {s['median_ms']:.1f} ms, p95 {s['p95_ms']:.1f} ms, "
        f"max {s['max_ms']:.1f} ms (frame interval {s['budget_ms']:.1f} ms; first, cold frame "
        f"{r.latency[0] * 1e3:.1f} ms, solved before the clock starts); "
        f"{r.iters[solved].mean() if solved.any() else 0:.1f} iterations/frame"
    )
    if args.fast:
        print(f"kept up: {'yes' if s['keeps_up'] else 'no'} (p95 latency vs the frame interval)")
    else:
        n = report(r, rec.fps)
        if n["frames_after_warmup"] == 0:
            verdict = "n/a (the replay is not longer than a second)"
        elif n["late_after_warmup"] == 0 and n["dropped_after_warmup"] == 0:
            verdict = "yes"
        else:
            verdict = "no"
        print(
            f"kept up after the first second: {verdict} ({n['late_after_warmup']} late and "
            f"{n['dropped_after_warmup']} dropped of {n['frames_after_warmup']} frames); "
            f"overall {n['late']} late, {n['dropped']} dropped of {n['frames']}"
        )
    if args.out:
        from motionprior.data.io import save_bvh

        save_bvh(Motion(Path(args.recording).stem, rec.fps, skeleton, r.root, r.local), args.out)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
