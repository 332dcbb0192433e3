"""motionprior-stream on loopback: a bounded replay of a real clip's markers sent over OSC/UDP
(127.0.0.1 only), solved live, the pose sent out VMC-style; nothing lost and the recorded BVH
equal to the offline reconstruction of the same samples. Frames go in lockstep (the next once
a pose came back): no assertion depends on this machine's speed."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest
import yaml
from pythonosc.osc_bundle import OscBundle

from motionprior.cli.stream import (
    LiveServer,
    end_message,
    frame_message,
    main,
    record_bvh,
)
from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.io import read_bvh, save_bvh
from motionprior.data.io.recording import quaternions_to_rotations, rotations_to_quaternions
from motionprior.data.motion import Motion
from motionprior.data.paths import config_dir
from motionprior.evaluation.corruption import burst_mask
from motionprior.evaluation.prior_cache import training_windows
from motionprior.features import PoseFeaturizer
from motionprior.priors import build_prior
from motionprior.recon.markers import load_markerset, synthesize_markers
from motionprior.recon.reconstructor import ReconConfig, Reconstructor, sequences_from_markers
from motionprior.recon.stream import StreamingReconstructor

FPS = 60
FRAMES = 150  # 2.5 s


@pytest.fixture(scope="module")
def setup(data_dir, tmp_path_factory):
    """A tiny FA prior (K=4, d=2) on five Bandai walks; a sixth, held out, gives sparse6
    markers with orientations and bursts of missing samples (synthetic corruption)."""
    cat = Catalog.read(data_dir)
    clips = cat.select(category="walking", skeleton="bandai-bvh").clips[:6]
    motions = load_canonical(cat, clips, FPS, tmp_path_factory.mktemp("motions"), progress=False)
    train, test = motions[:5], motions[5].slice(0, FRAMES)
    feat = PoseFeaturizer.fit(train)
    X = training_windows(train, feat, window=1, stride=8)
    prior = build_prior("fa", n_components=4, latent_dim=2, max_iter=20, seed=0).fit(X)
    ms = load_markerset("sparse6")
    pos, rot = synthesize_markers(test, ms)
    missing = burst_mask(FRAMES, len(ms), 0.1, 6, np.random.default_rng(1))
    pos[missing], rot[missing] = np.nan, np.nan
    cfg = ReconConfig(**yaml.safe_load((config_dir() / "recon" / "gn.yaml").read_text()))
    return feat, prior, ms, test, pos, rot, cfg


def test_loopback_stream_loses_nothing_and_records_the_offline_poses(setup, tmp_path):
    feat, prior, ms, test, pos, rot, cfg = setup
    rec = Reconstructor(feat, prior, ms, test.skeleton, cfg)
    stream = StreamingReconstructor(rec, test.skeleton, max_iter=5)
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(5.0)
    server = LiveServer(stream, ("127.0.0.1", 0), sink.getsockname(), orientations=True)
    out = {}
    # idle_timeout / recv timeouts only bound a hung test; nothing below asserts on time
    thread = threading.Thread(target=lambda: out.setdefault("res", server.serve(idle_timeout=60)))
    thread.start()
    sink.settimeout(60.0)
    send = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    bundles = []
    # lockstep, as a bounded loop: frame k is sent once the pose of frame k - 1 came back, so
    # what is checked is the protocol (every frame through, in order, as offline), not
    # whether this machine solves 60 frames a second (that is bench/'s)
    for k in range(FRAMES):
        send.sendto(frame_message(k, time.monotonic(), pos[k], rot[k]), server.address)
        bundles.append(OscBundle(sink.recv(65536)))
    send.sendto(end_message(), server.address)
    thread.join(60)
    server.close()
    send.close()
    sink.close()
    res = out["res"]
    assert res.frames == FRAMES and res.dropped == 0 and res.out_of_order == 0
    assert res.frame_ids == list(range(FRAMES))
    assert len(bundles) == FRAMES
    msgs = {m.address: m.params for m in bundles[10]}
    hips = next(m.params for m in bundles[10] if m.address == "/VMC/Ext/Root/Pos")
    assert hips[0] == "Hips" and len(hips) == 8
    assert msgs["/motionprior/pose"][0] == 10
    bones = [m.params[0] for m in bundles[10] if m.address == "/VMC/Ext/Bone/Pos"]
    assert {"Hips", "LeftUpperArm", "RightLowerLeg", "Head"} <= set(bones)
    q = np.array(hips[4:])  # x, y, z, w of a unit quaternion
    assert abs(np.linalg.norm(q) - 1) < 1e-5
    s = res.summary()
    print(
        f"\nloopback {FRAMES} frames at {FPS} Hz: end-to-end latency median "
        f"{s['latency_median_ms']:.2f} ms, p95 {s['latency_p95_ms']:.2f} ms; solve p95 "
        f"{s['solve_p95_ms']:.2f} ms; dropped {s['dropped']}"
    )
    assert np.isfinite(res.latency_s).all() and min(res.latency_s) > 0
    # the recorded BVH is the offline reconstruction of the samples that were sent
    live_bvh = tmp_path / "live.bvh"
    record_bvh(res, test.skeleton, FPS, live_bvh)
    sent_rot = quaternions_to_rotations(rotations_to_quaternions(rot))
    offline_cfg = ReconConfig(**{**cfg.__dict__, "max_iter": 5, "first_max_iter": 5})
    offline = Reconstructor(feat, prior, ms, test.skeleton, offline_cfg).reconstruct(
        sequences_from_markers([test.skeleton], [pos], [sent_rot])
    )
    off_bvh = tmp_path / "offline.bvh"
    save_bvh(
        Motion(
            "live",
            FPS,
            test.skeleton,
            offline.root_positions[0].numpy(),
            offline.local_rotations[0].numpy(),
        ),
        off_bvh,
    )
    a, b = read_bvh(live_bvh), read_bvh(off_bvh)
    assert np.abs(a.local_rotations - b.local_rotations).max() < 1e-6
    assert np.abs(a.root_positions - b.root_positions).max() < 1e-6
    assert live_bvh.read_text() == off_bvh.read_text()


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["--prior", str(tmp_path / "nope.pt")]) == 2
    err = capsys.readouterr().err.strip()
    assert "nope.pt" in err and "\n" not in err
    assert main(["--prior", str(tmp_path / "x.pt"), "--listen", "localhost"]) == 2
    assert "--listen must be host:port" in capsys.readouterr().err
