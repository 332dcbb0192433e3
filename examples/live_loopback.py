"""A 60 s live replay over loopback: motionprior-stream in its own process, fed at 120 Hz.

    python examples/live_loopback.py                 # 60 s at 120 Hz, sparse6 with orientations
    python examples/live_loopback.py --seconds 10 --components 8

What it does: fits (once; cached in runs/live_loopback/) an fa prior (K=50, d=5 by default)
on the catalog's walking clips but one at 120 Hz, and takes the held-out clip's sparse6
markers (positions and orientations, 10% of samples missing in bursts of 12 frames -- a
synthetic corruption of a real clip), played forwards then backwards until the replay lasts
`--seconds` (the walks are shorter than a minute; ping-pong keeps the motion continuous).
Then it starts ``motionprior-stream`` (``python -m motionprior.cli.stream``: recon gn, one
torch thread, ``--record``) as a subprocess listening on 127.0.0.1, sends every frame at its
capture time as one OSC message, receives the VMC-style pose bundles on another loopback
port, and prints: frames sent / solved / received, dropped frames, end-to-end latency (send
time -> pose bundle received here; and the server's own send -> pose sent) median / p95 /
max against the 8.3 ms frame interval, and whether the recorded BVH equals the offline
reconstruction of the same samples (same solver, same per-frame budget; a separate process
may round differently in the last digits, so equal means within 1e-9).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import torch
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from motionprior.cli.stream import POSE_ADDRESS, end_message, frame_message  # noqa: E402
from motionprior.data.cache import load_canonical  # noqa: E402
from motionprior.data.catalog import Catalog  # noqa: E402
from motionprior.data.io import save_bvh  # noqa: E402
from motionprior.data.io.recording import quaternions_to_rotations, rotations_to_quaternions  # noqa: E402
from motionprior.data.motion import Motion  # noqa: E402
from motionprior.data.paths import config_dir  # noqa: E402
from motionprior.evaluation.corruption import burst_mask  # noqa: E402
from motionprior.evaluation.prior_cache import training_windows  # noqa: E402
from motionprior.features import PoseFeaturizer  # noqa: E402
from motionprior.inputs import load_motion_file  # noqa: E402
from motionprior.priors import build_prior, load_prior  # noqa: E402
from motionprior.recon.markers import load_markerset, synthesize_markers  # noqa: E402
from motionprior.recon.reconstructor import (  # noqa: E402
    ReconConfig,
    Reconstructor,
    sequences_from_markers,
)

FPS = 120
HELD_OUT = "TMoCo__InverseKinematics/bvh/02_01"


def prior_files(cat: Catalog, out: Path, K: int, d: int) -> tuple[Path, list]:
    """prior.pt + featurizer.json (as motionprior-fit writes) of an fa prior on the walks."""
    out.mkdir(parents=True, exist_ok=True)
    pt = out / f"fa-K{K}-d{d}" / "prior.pt"
    take = next(c.take_id for c in cat.clips if c.key == HELD_OUT)
    clips = [c for c in cat.select(category="walking").clips if c.take_id != take]
    if not pt.exists():
        pt.parent.mkdir(parents=True, exist_ok=True)
        motions = load_canonical(cat, clips, FPS, REPO / "runs" / "cache" / "motions", False)
        feat = PoseFeaturizer.fit(motions)
        X = training_windows(motions, feat, window=1, stride=4)
        print(f"fitting fa K={K} d={d} on {X.shape[0]} windows of {len(clips)} walks ...")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prior = build_prior("fa", n_components=K, latent_dim=d, max_iter=60, seed=0).fit(X)
        prior.save(pt)
        meta = {"featurizer": feat.state_dict(), "window": 1, "data": {"fps": FPS}}
        meta["clips"] = [c.key for c in clips]
        (pt.parent / "featurizer.json").write_text(json.dumps(meta))
    return pt, clips


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--components", type=int, default=50)
    ap.add_argument("--latent", type=int, default=5)
    ap.add_argument("--max-iter", type=int, default=5, help="per-frame budget")
    ap.add_argument("--port", type=int, default=9137)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    cat = Catalog.read(REPO.parent / "shared" / "data")
    out = REPO / "runs" / "live_loopback"
    pt, _ = prior_files(cat, out, args.components, args.latent)
    clip = next(c for c in cat.clips if c.key == HELD_OUT)
    motion = load_canonical(cat, [clip], FPS, REPO / "runs" / "cache" / "motions", False)[0]
    ms = load_markerset("sparse6")
    pos, rot = synthesize_markers(motion, ms)
    T = int(round(args.seconds * FPS))
    idx = np.concatenate([np.arange(len(pos)), np.arange(len(pos))[::-1][1:-1]])
    idx = np.resize(idx, T)  # forwards, backwards, ... for the replay's length
    pos, rot = pos[idx], rot[idx]
    miss = burst_mask(T, len(ms), 0.1, 12, np.random.default_rng(0))
    pos[miss], rot[miss] = np.nan, np.nan
    # what the server decodes: the quaternions sent, as rotations (bit for bit)
    sent_rot = quaternions_to_rotations(rotations_to_quaternions(rot))

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 23)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(15.0)
    record = out / "live.bvh"
    server = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "motionprior.cli.stream",
            "--prior", str(pt),
            "--markerset", "sparse6",
            "--skeleton", str(cat.root / clip.path),
            "--orientations",
            "--fps", str(FPS),
            "--max-iter", str(args.max_iter),
            "--listen", f"127.0.0.1:{args.port}",
            "--send", f"127.0.0.1:{sink.getsockname()[1]}",
            "--frames", str(T),
            "--report", "10",
            "--record", str(record),
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        text=True,
        env={"PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"},
    )  # fmt: skip
    line = server.stdout.readline()
    print(line.strip())
    if not line.startswith("listening"):
        server.wait()
        return 1
    from pythonosc.osc_bundle import OscBundle

    arrived: dict[int, float] = {}

    def receive() -> None:  # the game engine's side
        try:
            while len(arrived) < T:
                data = sink.recv(65536)
                now = time.monotonic()
                for m in OscBundle(data):
                    if m.address == POSE_ADDRESS:
                        arrived[m.params[0]] = now - m.params[1]
        except TimeoutError:
            pass

    rx = threading.Thread(target=receive)
    rx.start()
    send = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target = ("127.0.0.1", args.port)
    time.sleep(0.5)
    start = time.monotonic()
    for k in range(T):
        wait = start + k / FPS - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        send.sendto(frame_message(k, time.monotonic(), pos[k], rot[k]), target)
    send.sendto(end_message(), target)
    rest = server.communicate(timeout=120)[0]
    rx.join(20)
    print(rest.strip())
    lat = np.array([arrived[k] for k in sorted(arrived)][1:]) * 1e3
    print(
        f"sent {T} frames ({T / FPS:.0f} s at {FPS} Hz); pose bundles received {len(arrived)}, "
        f"lost {T - len(arrived)}; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} "
        "cores (other processes compete with the server for them)"
    )
    print(
        f"end-to-end (send -> pose received), warm frames: median {np.median(lat):.2f} ms, "
        f"p95 {np.percentile(lat, 95):.2f} ms, max {lat.max():.2f} ms; frame interval "
        f"{1e3 / FPS:.2f} ms; over it: {(lat > 1e3 / FPS).mean() * 100:.1f}% of frames; "
        f"kept up: {'yes' if np.percentile(lat, 95) < 1e3 / FPS else 'no'}"
    )
    # the offline reconstruction of the same samples, same solver and budget
    prior = load_prior(pt)
    meta = json.loads((pt.parent / "featurizer.json").read_text())
    feat = PoseFeaturizer.from_state_dict(meta["featurizer"])
    cfg = yaml.safe_load((config_dir() / "recon" / "gn.yaml").read_text())
    cfg.update(max_iter=args.max_iter, first_max_iter=args.max_iter)
    skel = load_motion_file(cat.root / clip.path, "skeleton").canonical.skeleton
    rec = Reconstructor(feat, prior, ms, skel, ReconConfig(**cfg))
    res = rec.reconstruct(sequences_from_markers([skel], [pos], [sent_rot]))
    sec = res.frame_seconds[1:] * 1e3
    print(
        f"offline solve of the same samples in this process (no network): median "
        f"{np.median(sec):.2f} ms, p95 {np.percentile(sec, 95):.2f} ms per frame"
    )
    offline = out / "offline.bvh"
    local, root = res.local_rotations[0].numpy(), res.root_positions[0].numpy()
    save_bvh(Motion("live", FPS, skel, root, local), offline)
    from motionprior.data.io import read_bvh

    a, b = read_bvh(record), read_bvh(offline)
    d_rot = float(np.abs(a.local_rotations - b.local_rotations).max()) if a.num_frames == T else 1
    d_root = float(np.abs(a.root_positions - b.root_positions).max()) if a.num_frames == T else 1
    same = a.num_frames == T and d_rot < 1e-9 and d_root < 1e-9
    identical = record.read_text() == offline.read_text()
    print(
        f"recorded BVH vs the offline reconstruction of the same samples: {a.num_frames} / "
        f"{b.num_frames} frames, max difference {d_rot:.1e} (rotation matrix entries), "
        f"{d_root:.1e} m (root); files {'identical' if identical else 'differ in the last digits'}"
    )
    return 0 if same and len(arrived) == T else 1


if __name__ == "__main__":
    sys.exit(main())
