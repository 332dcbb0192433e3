"""MAP reconstruction: the analytic gradient, the solvers, and reconstructions of real clips."""

from __future__ import annotations

import numpy as np
import pytest
import roma
import torch

from motionprior.data import canonical
from motionprior.evaluation.metrics import sequence_errors
from motionprior.priors import build_prior
from motionprior.recon.markers import load_markerset, synthesize_markers
from motionprior.recon.reconstructor import (
    FrameEnergy,
    ReconConfig,
    Reconstructor,
    sequences_from_markers,
)
from motionprior.recon.solvers.lbfgs import batched_lbfgs
from motionprior.recon.solvers.lbfgs_torch import lbfgs_each


def frame_problem(walks, markerset: str, B: int = 3):
    feat, prior, test = walks
    ms = load_markerset(markerset)
    pos, rot = synthesize_markers(test, ms)
    seq = sequences_from_markers(
        [test.skeleton] * B, [pos[b * 5 :] for b in range(B)], [rot[b * 5 :] for b in range(B)]
    )
    return feat, prior, test, ms, seq


@pytest.mark.parametrize("markerset", ["sparse6", "full18"])
def test_analytic_gradient_equals_autograd(walks, markerset):
    feat, prior, test, ms, seq = frame_problem(walks, markerset)
    B = seq.positions.shape[0]
    torch.manual_seed(0)
    out = {}
    w = torch.rand(B, len(ms), dtype=torch.float64)  # some markers half-trusted
    for mode in ("analytic", "autograd"):
        rec = Reconstructor(feat, prior, ms, test.skeleton, ReconConfig(gradient=mode))
        energy = FrameEnergy(rec, seq.skeletons)
        if mode == "analytic":
            noise = 0.3 * torch.randn(B, rec.n_q, dtype=torch.float64)
        q = (rec.initial_q(seq) + noise).requires_grad_(True)
        hist = feat.from_motion(test).pose[3:4].expand(B, -1)
        e = energy(q, seq.positions[:, 4], seq.rotations[:, 4], w, hist, rec.priors[1])
        (g,) = torch.autograd.grad(e.sum(), q)
        out[mode] = (e.detach(), g)
    assert torch.allclose(out["analytic"][0], out["autograd"][0], rtol=1e-12)
    assert torch.allclose(out["analytic"][1], out["autograd"][1], rtol=1e-9, atol=1e-9)


def true_q(feat, motion, frame: int) -> torch.Tensor:
    """The unknowns q of one frame of a reference motion (root position, root and joint rotvecs)."""
    r = torch.as_tensor(motion.local_rotations[frame])
    rv = roma.rotmat_to_rotvec(r[[0, *feat.moving]])
    return torch.cat([torch.as_tensor(motion.root_positions[frame]), rv.reshape(-1)])


def test_row_subset_gives_the_same_iterates(walks):
    """Evaluating only the problems still running changes nothing but the cost."""
    feat, prior, test, ms, seq = frame_problem(walks, "sparse6", B=4)
    rec = Reconstructor(feat, prior, ms, test.skeleton, ReconConfig())
    energy = FrameEnergy(rec, seq.skeletons)
    args = (seq.positions[:, 0], seq.rotations[:, 0], torch.ones(4, len(ms), dtype=torch.float64))
    hist = torch.zeros(4, 0, dtype=torch.float64)
    prior0 = rec.priors[0]
    torch.manual_seed(1)
    q0 = torch.stack([true_q(feat, test, 5 * b) for b in range(4)])
    q0 = q0 + 0.05 * torch.randn_like(q0) * torch.tensor([0.0, 1.0, 2.0, 4.0])[:, None]
    kw = {"max_iter": 60, "tolerance_change": 1e-3, "tolerance_grad": 1.0}  # the defaults
    full = batched_lbfgs(lambda x: energy(x, *args, hist, prior0), q0, **kw)
    sub = batched_lbfgs(
        lambda x, rows: energy(x, *args, hist, prior0, rows), q0, row_subset=True, **kw
    )
    each = lbfgs_each(lambda x: energy(x, *args, hist, prior0), q0, **kw)
    assert torch.equal(full.n_iter, sub.n_iter) and torch.allclose(full.x, sub.x, atol=1e-9)
    assert torch.equal(full.n_iter, each.n_iter) and torch.allclose(full.x, each.x, atol=1e-9)
    assert len(set(full.n_iter.tolist())) > 1, full.n_iter  # they stop at different times


def reconstruct(walks, markerset, prior_on=True, **cfg):
    feat, prior, test, ms, _ = frame_problem(walks, markerset)
    pos, rot = synthesize_markers(test, ms)
    rec = Reconstructor(feat, prior if prior_on else None, ms, test.skeleton, ReconConfig(**cfg))
    out = rec.reconstruct(sequences_from_markers([test.skeleton], [pos], [rot]))
    e = sequence_errors(test, out.local_rotations[0].numpy(), out.root_positions[0].numpy())
    return e, out, feat


def test_full18_with_exact_markers_is_nearly_exact(walks):
    e, _, feat = reconstruct(walks, "full18", prior_on=False, sigma_p=0.002, sigma_r=0.005)
    assert e.pos_cm.mean() < 0.5
    # spine and collar twists about their own bones are not observable even from 18 markers
    # (on the geometric body a collar's twist trades against its shoulder's): the rest is exact
    unpinned = {"spine", "spine1", "spine2", "l_collar", "r_collar", "l_shoulder", "r_shoulder"}
    pinned = [j for j in feat.moving if canonical.JOINTS[j] not in unpinned]
    assert e.rot_deg[:, pinned].mean() < 1.0


def test_prior_beats_ik_with_sparse6(walks):
    e_prior, out, feat = reconstruct(walks, "sparse6")
    e_ik, _, _ = reconstruct(walks, "sparse6", prior_on=False)
    deg = lambda e: e.rot_deg[:, feat.moving].mean()  # noqa: E731
    print(f"\nsparse6 held-out CMU walk: fa prior {deg(e_prior):.1f} deg, IK {deg(e_ik):.1f} deg")
    assert deg(e_prior) < 0.7 * deg(e_ik)
    assert np.isfinite(out.local_rotations.numpy()).all()


def test_missing_markers_drop_out(walks):
    """NaN markers (a whole marker missing for a stretch) give a finite reconstruction."""
    feat, prior, test, ms, _ = frame_problem(walks, "sparse6")
    pos, rot = synthesize_markers(test, ms)
    pos[20:50, 2] = np.nan
    rot[20:50, 2] = np.nan
    rec = Reconstructor(feat, prior, ms, test.skeleton, ReconConfig())
    out = rec.reconstruct(sequences_from_markers([test.skeleton], [pos], [rot]))
    assert torch.isfinite(out.local_rotations).all()
    e = sequence_errors(test, out.local_rotations[0].numpy(), out.root_positions[0].numpy())
    assert e.pos_cm[20:50].mean() < 15


def test_batched_sequences_match_one_by_one(walks):
    """Solving sequences in one batch gives each the result it gets alone: the same iterates
    for a fixed budget; at the default (loose) tolerances, the same errors."""
    feat, prior, test, ms, seq = frame_problem(walks, "sparse6", B=3)
    seq.positions, seq.rotations = seq.positions[:, :20], seq.rotations[:, :20]
    seq.lengths = torch.full((3,), 20)
    # a short fixed budget: the same iterates (round-off cannot grow over a few steps)
    short = {"tolerance_grad": 1e-9, "tolerance_change": 1e-12, "max_iter": 3, "first_max_iter": 5}
    for cfg, atol in [(short, 1e-8), ({}, None)]:
        rec = Reconstructor(feat, prior, ms, test.skeleton, ReconConfig(**cfg))
        together = rec.reconstruct(seq)
        for b in range(3):
            one = sequences_from_markers(
                [test.skeleton], [seq.positions[b].numpy()], [seq.rotations[b].numpy()]
            )
            alone = rec.reconstruct(one)
            if atol is not None:
                assert torch.allclose(
                    together.local_rotations[b], alone.local_rotations[0], atol=atol
                )
            else:
                ref = test.slice(5 * b, 5 * b + 20)
                e1 = sequence_errors(
                    ref, together.local_rotations[b].numpy(), together.root_positions[b].numpy()
                )
                e2 = sequence_errors(
                    ref, alone.local_rotations[0].numpy(), alone.root_positions[0].numpy()
                )
                # the loose default tolerances fix each answer to ~0.5 deg only (solver path)
                assert abs(e1.rot_deg.mean() - e2.rot_deg.mean()) < 0.5


def test_rows_with_different_priors_share_a_batch(walks):
    """The folds of an evaluation share one batch: each row uses its own group's prior."""
    feat, prior_a, test, ms, seq = frame_problem(walks, "sparse6", B=2)
    seq.positions, seq.rotations = seq.positions[:, :8], seq.rotations[:, :8]
    X = torch.randn(500, prior_a.n_features, dtype=torch.float64) * 0.3
    prior_b = build_prior("isotropic", n_components=3, seed=0).fit(X)
    short = ReconConfig(
        solver="batched", tolerance_grad=1e-9, tolerance_change=1e-12, max_iter=3, first_max_iter=5
    )
    both = Reconstructor(feat, [prior_a, prior_b], ms, test.skeleton, short)
    mixed = both.reconstruct(seq, groups=[1, 0])
    for b, prior in [(0, prior_b), (1, prior_a)]:
        alone = Reconstructor(feat, prior, ms, test.skeleton, short).reconstruct(
            sequences_from_markers(
                [test.skeleton], [seq.positions[b].numpy()], [seq.rotations[b].numpy()]
            )
        )
        assert torch.allclose(mixed.local_rotations[b], alone.local_rotations[0], atol=1e-8)
    with pytest.raises(ValueError, match="groups"):
        both.reconstruct(seq, groups=[0, 2])


@pytest.mark.parametrize("solver", ["gn", "batched"])
def test_multi_start_cold_frame_is_never_worse_than_one_start(walks, solver):
    """The cold first frame from first_starts starts keeps the lowest solution, and the usual
    single start is always among them: its energy can only go down."""
    feat, prior, test = walks
    ms = load_markerset("sparse6")
    pos, rot = synthesize_markers(test, ms)
    B = 4
    seq = sequences_from_markers(
        [test.skeleton] * B, [pos[b * 20 :] for b in range(B)], [rot[b * 20 :] for b in range(B)]
    )
    energy = {}
    for starts in (1, 6):
        cfg = ReconConfig(solver=solver, first_starts=starts, first_max_iter=30)
        rec = Reconstructor(feat, prior, ms, test.skeleton, cfg)
        frame = rec.start(seq.skeletons).step(seq.positions[:, 0], seq.rotations[:, 0])
        assert frame.q.shape == (B, rec.n_q) and torch.isfinite(frame.q).all()
        energy[starts] = frame.energy
    assert (energy[6] <= energy[1] + 1e-6 * energy[1].abs().clamp_min(1.0)).all()
