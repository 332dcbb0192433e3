"""CUDA gives the CPU's answers: forward kinematics (and its gradients), an EM fit, log_prob, and
a Gauss-Newton reconstruction offline and streamed, on real clips. Marked `cuda` (`pytest -m
cuda`); on a machine without a CUDA device every test here is collected and reported as skipped
with the reason "no CUDA device". Speed on the device: `make bench-gpu`."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.io import load_motion
from motionprior.evaluation.prior_cache import training_windows
from motionprior.features import PoseFeaturizer
from motionprior.ops.kinematics import SMALL_BATCH, ForwardKinematics
from motionprior.priors import build_prior
from motionprior.recon.markers import load_markerset, synthesize_markers
from motionprior.recon.reconstructor import ReconConfig, Reconstructor, sequences_from_markers
from motionprior.recon.stream import StreamingReconstructor

pytestmark = [
    pytest.mark.cuda,
    pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device"),
]
CLIP = "cyun9601__CMU-MOCAP-Data/data/CMU/asfamc/subjects/01/01_01.amc"
FPS, FRAMES = 30, 20


@pytest.fixture(scope="module")
def walks(data_dir, tmp_path_factory):
    """Six Bandai walks at 30 Hz (training windows) and a seventh held out (markers)."""
    cat = Catalog.read(data_dir)
    clips = cat.select(category="walking", skeleton="bandai-bvh").clips[:7]
    motions = load_canonical(cat, clips, FPS, tmp_path_factory.mktemp("motions"), progress=False)
    feat = PoseFeaturizer.fit(motions[:6])
    X = training_windows(motions[:6], feat, window=1, stride=2)
    return feat, X, motions[6].slice(0, FRAMES)


@pytest.mark.parametrize("batch", [7, SMALL_BATCH + 100], ids=["small", "level"])
def test_fk_and_its_gradients_match_the_cpu(data_dir, batch):
    m = load_motion(data_dir / CLIP)
    idx = np.arange(batch) % m.num_frames
    results = []
    for device in ("cpu", "cuda"):
        fk = ForwardKinematics(m.skeleton).to(device)
        root = torch.as_tensor(m.root_positions[idx], device=device).requires_grad_(True)
        local = torch.as_tensor(m.local_rotations[idx], device=device).requires_grad_(True)
        pos, rot = fk(root, local)
        (pos.square().sum() + rot.sum()).backward()
        results.append([t.detach().cpu() for t in (pos, rot, root.grad, local.grad)])
    for a, b in zip(*results, strict=True):
        torch.testing.assert_close(b, a, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("name", ["fa", "diag", "full"])
def test_em_fit_and_log_prob_match_the_cpu(walks, name):
    _, X, _ = walks
    kw = {"n_components": 4, "latent_dim": 3, "max_iter": 200, "tol": 1e-6, "reg_covar": 3e-2}
    cpu = build_prior(name, **kw).fit(X)
    gpu = build_prior(name, **kw).fit(X.cuda())
    assert gpu.means.device.type == "cuda"
    print(f"\n{name}: train loglik cpu {cpu.train_loglik_:.9f} cuda {gpu.train_loglik_:.9f}")
    assert gpu.train_loglik_ == pytest.approx(cpu.train_loglik_, rel=1e-6)
    torch.testing.assert_close(gpu.means.cpu(), cpu.means, rtol=0, atol=1e-4)
    for dtype, tol in ((torch.float64, 1e-9), (torch.float32, 1e-3)):
        got = gpu.log_prob(X.to("cuda", dtype))
        assert got.device.type == "cuda" and got.dtype == dtype
        torch.testing.assert_close(got.cpu().double(), cpu.log_prob(X), rtol=tol, atol=tol * 10)


def test_gauss_newton_and_stream_reconstruction_match_the_cpu(walks):
    feat, X, test = walks
    prior = build_prior("fa", n_components=4, latent_dim=4, max_iter=20, seed=0).fit(X)
    ms = load_markerset("sparse6")
    pos, rot = synthesize_markers(test, ms)
    out, streamed = {}, {}
    for device in ("cpu", "cuda"):
        rec = Reconstructor(
            feat, copy.deepcopy(prior), ms, test.skeleton, ReconConfig(device=device)
        )
        out[device] = rec.reconstruct(sequences_from_markers([test.skeleton], [pos], [rot]))
        stream = StreamingReconstructor(rec, test.skeleton)
        streamed[device] = np.stack(
            [stream.step(pos[t], rot[t]).local_rotations for t in range(FRAMES)]
        )
    a, b = out["cpu"], out["cuda"]
    diff = (b.local_rotations.cpu() - a.local_rotations).abs().max().item()
    print(f"\nGN offline: max rotation-entry difference cuda - cpu {diff:.2e}")
    assert diff < 1e-6
    torch.testing.assert_close(b.root_positions.cpu(), a.root_positions, rtol=0, atol=1e-6)
    assert np.abs(streamed["cuda"] - streamed["cpu"]).max() < 1e-6
