"""Replay a marker recording through the streaming reconstructor in real time; report latency.

    python examples/replay_stream.py take.csv --prior runs/priors/fa-walking-self/prior.pt
    python examples/replay_stream.py take.npz --prior .../prior.pt --skeleton subject.bvh \
        --max-iter 8 --threads 1 --out take_stream.bvh

Frame k of the recording "arrives" (k - 1) / fps seconds after the cold first frame is solved
(the script sleeps until then, as a live capture would deliver it), is solved by
`StreamingReconstructor.step`, and its pose is ready some latency later. Reported: the solve
latency (median, p95, max) over the warm frames, and whether the stream kept up: every pose
ready before the next frame arrived. A late frame is still solved (nothing is dropped); the
lag shows how far behind the stream fell. `--fast` solves without sleeping (then "kept up"
compares the p95 latency with the frame interval). The prior is a saved one (motionprior-fit:
prior.pt with featurizer.json beside it); the markerset is the one whose marker names the
recording has.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from motionprior.cli.reconstruct import (
    InputError,
    load_motion_file,
    load_saved_prior,
    read_markers,
)
from motionprior.markers import load_markerset
from motionprior.motion import Motion
from motionprior.paths import config_dir
from motionprior.reconstruct import ReconConfig, Reconstructor
from motionprior.recording import Recording, read_recording
from motionprior.stream import StreamingReconstructor, latency_summary
from motionprior.template import template_skeleton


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


def replay(
    stream: StreamingReconstructor,
    positions: np.ndarray,
    rotations: np.ndarray | None,
    fps: float,
    realtime: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Feed (T, M, 3) positions [(T, M, 3, 3) rotations] at `fps`; returns local (T, J, 3, 3),
    root (T, 3), latency (T,) s, lag (T,) s (pose ready - frame arrival), iterations (T,).

    Frame 0 is the cold start (like a calibration pose): the clock starts once it is solved,
    and frame k >= 1 arrives (k - 1) / fps later.
    """
    T = positions.shape[0]
    local, root = [], []
    latency, lag, iters = np.zeros(T), np.zeros(T), np.zeros(T, dtype=np.int64)
    start = time.perf_counter()
    for k in range(T):
        arrival = start + (k - 1) / fps if k else start
        if realtime:
            wait = arrival - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
        else:
            arrival = time.perf_counter()
        f = stream.step(positions[k], None if rotations is None else rotations[k])
        lag[k] = time.perf_counter() - arrival
        if k == 0:
            start = time.perf_counter()
        latency[k], iters[k] = f.latency_s, f.n_iter
        local.append(f.local_rotations)
        root.append(f.root_position)
    return np.stack(local), np.stack(root), latency, lag, iters


def _first(rec: Recording, seconds: float) -> tuple[np.ndarray, np.ndarray | None]:
    n = max(1, int(round(seconds * rec.fps)))
    return rec.positions[:n], None if rec.rotations is None else rec.rotations[:n]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", help="a .csv or .npz marker recording (motionprior.recording)")
    ap.add_argument("--prior", required=True, help="a saved prior.pt (featurizer.json beside it)")
    ap.add_argument("--markerset", help="default: the one with the recording's marker names")
    ap.add_argument("--skeleton", help="a motion file of the subject (default: template body)")
    ap.add_argument("--max-iter", type=int, default=None, help="iteration budget per frame")
    ap.add_argument("--first-max-iter", type=int, default=None, help="budget of frame 0")
    ap.add_argument("--recon", default="lbfgs", help="solver config conf/recon/<name>.yaml")
    ap.add_argument("--no-orientations", action="store_true", help="use positions only")
    ap.add_argument("--seconds", type=float, default=None, help="replay only the first seconds")
    ap.add_argument("--fast", action="store_true", help="do not sleep: solve as fast as possible")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (1 is often best)")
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
        prior, feat, window, prior_fps = load_saved_prior(args.prior)
        if args.skeleton:
            skeleton = load_motion_file(args.skeleton, "skeleton").canonical.skeleton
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
    local, root, latency, lag, iters = replay(
        stream, rec.positions, rotations, rec.fps, realtime=not args.fast
    )
    warm = slice(1, None) if rec.num_frames > 1 else slice(None)
    s = latency_summary(latency[warm], rec.fps)
    interval = 1.0 / rec.fps
    late = int((lag[warm] > interval).sum())
    print(
        f"latency: median {s['median_ms']:.1f} ms, p95 {s['p95_ms']:.1f} ms, "
        f"max {s['max_ms']:.1f} ms (frame interval {s['budget_ms']:.1f} ms; first, cold frame "
        f"{latency[0] * 1e3:.1f} ms); {iters[warm].mean():.1f} iterations/frame"
    )
    if args.fast:
        print(f"kept up: {'yes' if s['keeps_up'] else 'no'} (p95 latency vs the frame interval)")
    elif late == 0:
        print("kept up: yes (every pose was ready before the next frame arrived)")
    else:
        print(
            f"kept up: no ({late} of {lag[warm].size} frames late; worst lag "
            f"{lag.max() * 1e3:.1f} ms, at the end {lag[-1] * 1e3:.1f} ms)"
        )
    if args.out:
        from motionprior.io import save_bvh

        save_bvh(Motion(Path(args.recording).stem, rec.fps, skeleton, root, local), args.out)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
