"""Streaming reconstruction: the offline poses frame by frame, clean resets, iteration budgets."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.evaluation.corruption import burst_mask
from motionprior.evaluation.prior_cache import training_windows
from motionprior.features import PoseFeaturizer
from motionprior.priors import build_prior
from motionprior.recon.markers import load_markerset, synthesize_markers
from motionprior.recon.reconstructor import ReconConfig, Reconstructor, sequences_from_markers
from motionprior.recon.stream import StreamFrame, StreamingReconstructor, latency_summary

FPS = 30
FRAMES = 30


@pytest.fixture(scope="module")
def setup(data_dir, tmp_path_factory):
    """A small FA prior on six Bandai walks at 30 Hz; a seventh, held out, gives the markers
    (sparse6, positions and orientations, with bursts of missing samples)."""
    cat = Catalog.read(data_dir)
    clips = cat.select(category="walking", skeleton="bandai-bvh").clips[:7]
    cache = tmp_path_factory.mktemp("motions")
    motions = load_canonical(cat, clips, FPS, cache, progress=False)
    train, test = motions[:6], motions[6].slice(0, FRAMES)
    feat = PoseFeaturizer.fit(train)
    X = training_windows(train, feat, window=1, stride=2)
    prior = build_prior("fa", n_components=4, latent_dim=4, max_iter=20, seed=0).fit(X)
    ms = load_markerset("sparse6")
    pos, rot = synthesize_markers(test, ms)
    missing = burst_mask(FRAMES, len(ms), 0.2, 5, np.random.default_rng(0))
    pos[missing], rot[missing] = np.nan, np.nan
    return feat, prior, ms, test, pos, rot


@pytest.fixture(scope="module")
def default_run(setup):
    """The offline reconstruction with the default config: (Reconstructor, Reconstruction)."""
    return offline(setup)


def offline(setup, **cfg):
    feat, prior, ms, test, pos, rot = setup
    rec = Reconstructor(feat, prior, ms, test.skeleton, ReconConfig(**cfg))
    out = rec.reconstruct(sequences_from_markers([test.skeleton], [pos], [rot]))
    return rec, out


def stream_all(stream: StreamingReconstructor, pos, rot, n: int | None = None) -> list[StreamFrame]:
    n = pos.shape[0] if n is None else n
    return [stream.step(pos[t], rot[t]) for t in range(n)]


def test_stream_gives_the_offline_poses(setup, default_run):
    feat, prior, ms, test, pos, rot = setup
    rec, out = default_run
    stream = StreamingReconstructor(rec, test.skeleton)
    frames = stream_all(stream, pos, rot)
    local = np.stack([f.local_rotations for f in frames])
    root = np.stack([f.root_position for f in frames])
    assert local.shape == (FRAMES, test.skeleton.num_joints, 3, 3) and root.shape == (FRAMES, 3)
    assert np.abs(local - out.local_rotations[0].numpy()).max() < 1e-6
    assert np.abs(root - out.root_positions[0].numpy()).max() < 1e-6
    assert [f.n_iter for f in frames] == out.iterations[0].tolist()
    assert [f.frame for f in frames] == list(range(FRAMES)) and stream.frame == FRAMES
    assert np.isfinite(local).all() and all(f.latency_s > 0 for f in frames)
    s = latency_summary(np.array([f.latency_s for f in frames[1:]]), FPS)
    print(
        f"\nstream latency over {s['frames']} warm frames: median {s['median_ms']:.1f} ms, "
        f"p95 {s['p95_ms']:.1f} ms, max {s['max_ms']:.1f} ms (frame interval "
        f"{s['budget_ms']:.1f} ms), {np.mean([f.n_iter for f in frames[1:]]):.1f} iterations"
    )


def test_reset_restarts_cleanly(setup, default_run):
    feat, prior, ms, test, pos, rot = setup
    rec, out = default_run
    stream = StreamingReconstructor(rec, test.skeleton)
    # another take first: the clip played backwards, so its warm start and history are wrong
    stream_all(stream, pos[::-1].copy(), rot[::-1].copy(), 12)
    assert stream.frame == 12
    stream.reset()
    assert stream.frame == 0
    frames = stream_all(stream, pos, rot, 10)
    local = np.stack([f.local_rotations for f in frames])
    assert np.abs(local - out.local_rotations[0, :10].numpy()).max() < 1e-6
    assert frames[0].frame == 0 and frames[0].n_iter == out.iterations[0, 0]


def test_fixed_iteration_budget_bounds_every_frame(setup, default_run):
    feat, prior, ms, test, pos, rot = setup
    rec, out = default_run
    assert int(out.iterations[0, 1:].max()) > 5  # the config's budget lets frames run longer
    budget = StreamingReconstructor(rec, test.skeleton, max_iter=5)
    frames = stream_all(budget, pos, rot)
    iters = [f.n_iter for f in frames]
    # (L-BFGS also stops at 1.25 max_iter evaluations, so a frame may use fewer iterations)
    assert 1 <= min(iters) and max(iters) <= 5, iters
    # the same as the offline solver given that budget in its config
    _, capped = offline(setup, max_iter=5, first_max_iter=5)
    assert capped.iterations[0].tolist() == iters
    local = np.stack([f.local_rotations for f in frames])
    assert np.abs(local - capped.local_rotations[0].numpy()).max() < 1e-6
    assert np.isfinite(local).all()
    lat = latency_summary(np.array([f.latency_s for f in frames[1:]]), FPS)
    print(
        f"\nbudget of 5 iterations: latency median {lat['median_ms']:.1f} ms, p95 "
        f"{lat['p95_ms']:.1f} ms, {np.mean(iters[1:]):.1f} iterations"
    )
    # a longer cold start, then the budget
    warm = StreamingReconstructor(rec, test.skeleton, max_iter=2, first_max_iter=50)
    frames = stream_all(warm, pos, rot, 6)
    assert frames[0].n_iter > 2 and max(f.n_iter for f in frames[1:]) <= 2
    with pytest.raises(ValueError, match="max_iter"):
        StreamingReconstructor(rec, test.skeleton, max_iter=0)


def test_step_checks_shapes_and_survives_a_frame_without_markers(setup):
    feat, prior, ms, test, pos, rot = setup
    rec = Reconstructor(feat, prior, ms, test.skeleton, ReconConfig())
    stream = StreamingReconstructor(rec, test.skeleton, max_iter=5)
    with pytest.raises(ValueError, match=r"\(6, 3\)"):
        stream.step(pos[0, :4])
    with pytest.raises(ValueError, match=r"\(6, 3, 3\)"):
        stream.step(pos[0], rot[0, :, :2])
    stream.step(pos[0])  # positions only
    with torch.no_grad():  # the caller's grad mode does not matter
        f = stream.step(np.full((6, 3), np.nan), None)  # every marker missing this frame
    assert np.isfinite(f.local_rotations).all() and np.isfinite(f.root_position).all()
    f = stream.step(pos[2], rot[2])
    assert np.isfinite(f.local_rotations).all() and f.frame == 2
    assert "max_iter=5" in repr(stream)
