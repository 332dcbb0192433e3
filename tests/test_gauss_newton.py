"""The structured per-frame solver (recon/solvers/gauss_newton.py, `recon=gn`): its Jacobians
against autograd, its energy against FrameEnergy, and its reconstructions of a held-out real walk
against L-BFGS (`recon=lbfgs`): accuracy, energies and robustness (speed: bench/bench_gn.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import roma
import torch
import yaml

from motionprior.data import canonical
from motionprior.data.paths import config_dir
from motionprior.evaluation.metrics import sequence_errors
from motionprior.ops.so3 import right_jacobian, root_tilt, tilt_jacobian
from motionprior.priors import FactorAnalyzerPrior, conditionals
from motionprior.recon.markers import load_markerset, synthesize_markers
from motionprior.recon.reconstructor import (
    FrameEnergy,
    ReconConfig,
    Reconstructor,
    sequences_from_markers,
)
from motionprior.recon.solvers import gauss_newton as gn
from motionprior.recon.solvers.lbfgs import batched_lbfgs

F64 = torch.float64


def recon_config(name: str, **kw) -> ReconConfig:
    """ReconConfig from conf/recon/<name>.yaml (what `recon=<name>` selects), with overrides."""
    cfg = yaml.safe_load((config_dir() / "recon" / f"{name}.yaml").read_text())
    return ReconConfig(**{**cfg, **kw})


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """Per-frame problems are small: one thread (what streaming uses), and on a loaded machine
    it also keeps the many small BLAS/LAPACK calls from waiting on descheduled threads."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def true_q(feat, motion, frames) -> torch.Tensor:
    """(B, n_q) unknowns of frames of a reference motion: root position, root and joint rotvecs."""
    r = torch.as_tensor(motion.local_rotations[frames])
    rv = roma.rotmat_to_rotvec(r[:, [0, *feat.moving]]).flatten(1)
    return torch.cat([torch.as_tensor(motion.root_positions[frames]), rv], dim=1)


def frame_batch(walks, markerset: str, frames=(10, 31, 52), noise: float = 0.2, seed: int = 0):
    """B per-frame problems of the held-out walk: perturbed true poses, markers, histories."""
    feat, prior, test = walks
    ms = load_markerset(markerset)
    pos, rot = synthesize_markers(test, ms)
    frames = list(frames)
    rec = Reconstructor(feat, prior, ms, test.skeleton, recon_config("gn"))
    energy = FrameEnergy(rec, [test.skeleton] * len(frames))
    gen = torch.Generator().manual_seed(seed)
    q = true_q(feat, test, frames)
    q = q + noise * torch.randn(q.shape, generator=gen, dtype=F64)
    c_pos, c_rot = torch.as_tensor(pos[frames]), torch.as_tensor(rot[frames])
    hist = feat.from_motion(test).pose[[f - 1 for f in frames]]
    return rec, energy, q, c_pos, c_rot, hist


def per_row_jacobian(fn, q: torch.Tensor) -> torch.Tensor:
    """(B, R, n) d fn(q)_b / d q_b of a row-independent fn: (B, n) -> (B, R), by autograd."""
    jac = torch.autograd.functional.jacobian(fn, q)  # (B, R, B, n)
    return torch.stack([jac[b, :, b] for b in range(q.shape[0])])


@pytest.mark.parametrize("markerset", ["sparse6", "full18"])
def test_marker_jacobian_matches_autograd(walks, markerset):
    rec, energy, q, c_pos, c_rot, _ = frame_batch(walks, markerset)
    w = torch.rand(c_pos.shape[:2], generator=torch.Generator().manual_seed(1), dtype=F64)
    w[0, 1] = 0.0  # a missing marker
    for rot in (c_rot, None):  # with and without orientation residuals
        c = rec.config
        args = (c_pos, rot, w, c.sigma_p, c.sigma_r, True, energy.offsets)
        res = energy.model.residuals(q, *args)
        ref = per_row_jacobian(lambda x, a=args: energy.model.residuals(x, *a).res, q)
        assert res.jac.shape == (q.shape[0], (6 if rot is not None else 3) * c_pos.shape[1], 69)
        assert torch.allclose(res.jac, ref, rtol=1e-9, atol=1e-9)
        # and 1/2 |res|^2 is E_lik through the reference FK (ForwardKinematics, MarkerLayer)
        auto = Reconstructor(
            rec.featurizer,
            None,
            rec.markerset,
            walks[2].skeleton,
            recon_config("gn", gradient="autograd"),
        )
        e_lik = FrameEnergy(auto, [walks[2].skeleton] * q.shape[0])(
            q, c_pos, rot, w, q[:, :0], None
        )
        assert torch.allclose(0.5 * res.res.square().sum(1), e_lik, rtol=1e-12)


@pytest.mark.parametrize("markerset", ["sparse6", "full18"])
def test_marker_position_hessian_matches_autograd(walks, markerset):
    """The second-order part of the position term's Hessian (what Newton adds to GN) is the
    autograd Hessian of E_pos minus J^T J, on real poses far from the markers."""
    rec, energy, q, c_pos, _, _ = frame_batch(walks, markerset, noise=0.3)
    w = torch.rand(c_pos.shape[:2], generator=torch.Generator().manual_seed(5), dtype=F64)
    c = rec.config
    auto = Reconstructor(
        rec.featurizer,
        None,
        rec.markerset,
        walks[2].skeleton,
        recon_config("gn", gradient="autograd"),
    )
    e_pos = FrameEnergy(auto, [walks[2].skeleton] * q.shape[0])
    m = energy.model.residuals(q, c_pos, None, w, c.sigma_p, c.sigma_r, True, energy.offsets)
    full = energy.model.position_hessian(q, m, w, c.sigma_p)
    low = energy.model.position_hessian(q, m, w, c.sigma_p, lower=True)
    for b in range(q.shape[0]):
        rows = torch.tensor([b])
        ref = torch.autograd.functional.hessian(
            lambda x, r=rows: e_pos(x[None], c_pos, None, w, q[:, :0], None, r)[0], q[b]
        )
        second = ref - m.jac[b].T @ m.jac[b]
        assert second[:3].abs().max() < 1e-6 * second.abs().max()  # nothing in the root position
        assert torch.allclose(full[b], second[3:, 3:], rtol=1e-9, atol=1e-9 * second.abs().max())
        assert torch.allclose(low[b].tril(), full[b].tril())


def test_tilt_jacobian_matches_autograd(walks):
    _, _, q, *_ = frame_batch(walks, "sparse6", noise=0.5)
    theta = q[:, 3:6]
    root = roma.rotvec_to_rotmat(theta)
    tilt, jac = tilt_jacobian(root, root @ right_jacobian(theta))
    ref = per_row_jacobian(lambda t: tilt_jacobian(roma.rotvec_to_rotmat(t), root)[0], theta)
    assert torch.allclose(jac, ref, atol=1e-10)
    # the same tilt as the pose vectors the prior is fit on
    from motionprior.recon.energy import pose_vector

    assert torch.allclose(tilt, pose_vector(q, root)[:, :3], atol=1e-12)


@pytest.mark.parametrize("route", ["dense", "lowrank"])
@pytest.mark.parametrize("k", [0, 1])
def test_energy_and_gradient_match_frame_energy(walks, k, route):
    """The structured energy is FrameEnergy's (exact conditional decomposition, exact pruning;
    or the factor analysers' joint precisions), and the gradient of the GN model is its
    autograd gradient; also far from the data, where
    the pruned components have to be brought back."""
    rec, energy, q, c_pos, c_rot, hist = frame_batch(walks, "sparse6", noise=0.05)
    hist, prior, cfg = hist[:, : k * rec.featurizer.dim], rec.priors[k], rec.config
    w = torch.ones(c_pos.shape[:2], dtype=F64)
    for x in (q, q + 0.5 * torch.randn(q.shape, generator=torch.Generator().manual_seed(2))):
        ref = energy(x.requires_grad_(True), c_pos, c_rot, w, hist, prior)
        (grad,) = torch.autograd.grad(ref.sum(), x)
        x = x.detach()
        make = {
            "dense": conditionals.conditional_prior,
            "lowrank": conditionals.lowrank_conditional,
        }
        fp = make[route](prior, rec.n_q - 3, F64, x.device).frame(hist)
        p = gn._Problems(c_pos, c_rot, w, energy.offsets, fp)
        pt = gn._evaluate(energy.model, p, x, cfg)
        g, h, _ = gn._curvature(energy.model, p, pt, cfg, "mixture")
        assert torch.allclose(pt.e, ref.detach(), rtol=1e-9)
        assert torch.allclose(g, grad, rtol=1e-7, atol=1e-6 * grad.abs().max().item())
        assert torch.linalg.eigvalsh(h).min() > -1e-6 * h.diagonal(dim1=1, dim2=2).max()


def test_pruned_prior_is_exact_and_small(walks):
    """Given the history, few components carry weight: the pruned mixture keeps only those,
    and is still the whole mixture's density to round-off anywhere."""
    feat, prior, test = walks
    pose = feat.from_motion(test).pose
    x, hist = pose[1:], pose[:-1]
    cp = conditionals.conditional_prior(prior, feat.dim, F64, x.device)
    fp = cp.frame(hist)
    assert fp.comps.numel() < prior.n_components
    for pts in (x, x + 0.3 * torch.randn(x.shape, generator=torch.Generator().manual_seed(3))):
        e, _, _ = conditionals.prior_energy(fp, pts)
        ref = -prior.log_prob(torch.cat([pts, hist], dim=1))
        assert torch.allclose(e, ref, rtol=1e-9, atol=1e-8)


def test_lowrank_route_matches_the_dense_conditionals(walks):
    """The factor analysers' low-rank route (joint precisions, all components) gives the dense
    conditionals' energy, gradient and GN matrix (sum_k g_k C_k^-1), for one problem (gathered
    components) and for a batch (one GEMM over all components)."""
    feat, prior, test = walks
    pose = feat.from_motion(test).pose
    x, hist = pose[1:], pose[:-1]
    x = x + 0.05 * torch.randn(x.shape, generator=torch.Generator().manual_seed(4), dtype=F64)
    dense = conditionals.conditional_prior(prior, feat.dim, F64, x.device)
    low = conditionals.lowrank_conditional(prior, feat.dim, F64, x.device)
    for rows in (slice(40, 41), slice(0, 64)):
        out = []
        for cond in (dense, low):
            fp = cond.frame(hist[rows])
            e, r, logits = conditionals.prior_energy(fp, x[rows])
            out.append((e, *conditionals.prior_curvature(fp, e, r, logits)))
        for a, b in zip(*out, strict=True):
            assert torch.allclose(a, b, rtol=1e-8, atol=1e-8 * b.abs().max().item())


def test_a_batch_can_mix_priors(walks):
    """Problems with different priors in one batch (an object with `group_priors` and `groups`,
    as reconstruct.GroupedPrior): each problem's energy is its own prior's, and its solution
    what it gets alone."""
    feat, prior, test = walks
    # another prior: the same components, reweighted, with shifted means
    w_other = prior.weights.flip(0) / prior.weights.sum()
    other = FactorAnalyzerPrior.from_params(
        w_other, prior.means + 0.05, prior.loadings.clone(), prior.noise.clone()
    )

    class Groups:
        group_priors = [prior, other]
        groups = torch.tensor([0, 1, 1])

    rec, energy, q, c_pos, c_rot, hist = frame_batch(walks, "sparse6", noise=0.05)
    w = torch.ones(c_pos.shape[:2], dtype=F64)
    fp = conditionals.frame_prior(Groups(), hist, rec.n_q - 3)
    x = torch.cat([root_tilt(roma.rotvec_to_rotmat(q[:, 3:6]))[0], q[:, 6:]], dim=1)
    window = torch.cat([x, hist], dim=1)
    ref = torch.stack(
        [-[prior, other][g].log_prob(window[b : b + 1])[0] for b, g in enumerate([0, 1, 1])]
    )
    assert torch.allclose(conditionals.prior_energy(fp, x)[0], ref, rtol=1e-9)
    cfg = recon_config("gn")
    res = gn.solve_frame(energy, q, c_pos, c_rot, w, hist, Groups(), cfg, 20)
    one = FrameEnergy(rec, [test.skeleton])
    for b, g in enumerate([0, 1, 1]):
        r = slice(b, b + 1)
        alone = gn.solve_frame(
            one, q[r], c_pos[r], c_rot[r], w[r], hist[r], [prior, other][g], cfg, 20
        )
        assert torch.allclose(alone.f[0], res.f[b], rtol=1e-9)


def reconstruct(walks, cfg: ReconConfig, markerset: str = "sparse6", prior_on: bool = True):
    feat, prior, test = walks
    ms = load_markerset(markerset)
    pos, rot = synthesize_markers(test, ms)
    rec = Reconstructor(feat, prior if prior_on else None, ms, test.skeleton, cfg)
    out = rec.reconstruct(sequences_from_markers([test.skeleton], [pos], [rot]))
    e = sequence_errors(test, out.local_rotations[0].numpy(), out.root_positions[0].numpy())
    return float(e.rot_deg[:, feat.moving].mean()), out, rec


def test_gn_matches_lbfgs_on_a_held_out_walk(walks):
    """recon=gn reconstructs the held-out walk at least as well as recon=lbfgs (within 5%), and
    on the same per-frame problems its final energies are not worse."""
    lb_cfg, gn_cfg = recon_config("lbfgs"), recon_config("gn")
    energy_fields = ("sigma_p", "sigma_r", "window", "prior_weight", "use_orientation")
    assert all(getattr(lb_cfg, f) == getattr(gn_cfg, f) for f in energy_fields)
    err_lb, out_lb, rec = reconstruct(walks, lb_cfg)
    err_gn, out_gn, _ = reconstruct(walks, gn_cfg)
    de_own = (out_gn.energy[0, 1:] - out_lb.energy[0, 1:]).mean().item()
    # the same problems: each frame with L-BFGS's history and warm start, solved by both
    feat, prior, test = walks
    T = out_lb.pose.shape[1]
    rv = roma.rotmat_to_rotvec(out_lb.local_rotations[0][:, [0, *feat.moving]]).flatten(1)
    q = torch.cat([out_lb.root_positions[0], rv], dim=1)  # L-BFGS's solutions as unknowns
    start, hist = 2 * q[1:-1] - q[:-2], out_lb.pose[0, 1:-1]
    pos, rot = synthesize_markers(test, rec.markerset)
    c_pos, c_rot = torch.as_tensor(pos[2:]), torch.as_tensor(rot[2:])
    w = torch.ones(c_pos.shape[:2], dtype=F64)
    energy = FrameEnergy(rec, [test.skeleton] * (T - 2))
    lb = batched_lbfgs(
        lambda x, rows=None: energy(x, c_pos, c_rot, w, hist, rec.priors[1], rows),
        start,
        max_iter=lb_cfg.max_iter,
        history_size=lb_cfg.history_size,
        tolerance_grad=lb_cfg.tolerance_grad,
        tolerance_change=lb_cfg.tolerance_change,
        row_subset=True,
    )
    res = gn.solve_frame(
        energy, start, c_pos, c_rot, w, hist, rec.priors[1], gn_cfg, gn_cfg.max_iter
    )
    with torch.no_grad():
        assert torch.allclose(energy(res.x, c_pos, c_rot, w, hist, rec.priors[1]), res.f)
    d = res.f - lb.f
    print(
        f"\nheld-out walk, sparse6: rot error L-BFGS {err_lb:.2f} deg, GN {err_gn:.2f} deg; "
        f"energy GN - L-BFGS per frame: {de_own:+.2f} (own histories), "
        f"{d.mean():+.2f} (same problems, GN lower on {(d < 0).float().mean():.0%})"
    )
    assert err_gn <= 1.05 * err_lb
    assert d.mean() <= 1e-3 and d.max() <= 1e-3 * lb.f.abs().max()
    assert np.isfinite(out_gn.local_rotations.numpy()).all()


def test_missing_markers_and_plain_ik(walks):
    """NaN markers drop out (a marker missing for a stretch, every marker missing for a frame),
    prior=None is plain IK; never a NaN."""
    feat, prior, test = walks
    ms = load_markerset("sparse6")
    pos, rot = synthesize_markers(test, ms)
    pos[20:50, 2], rot[20:50, 2] = np.nan, np.nan
    pos[60], rot[60] = np.nan, np.nan
    seq = sequences_from_markers([test.skeleton], [pos], [rot])
    for p in (prior, None):
        rec = Reconstructor(feat, p, ms, test.skeleton, recon_config("gn"))
        out = rec.reconstruct(seq)
        assert torch.isfinite(out.local_rotations).all() and torch.isfinite(out.energy).all()
        e = sequence_errors(test, out.local_rotations[0].numpy(), out.root_positions[0].numpy())
        assert e.pos_cm[20:50].mean() < (15 if p is not None else 40)
    # without orientations, too
    rec = Reconstructor(feat, prior, ms, test.skeleton, recon_config("gn"))
    out = rec.reconstruct(sequences_from_markers([test.skeleton], [pos], None))
    assert torch.isfinite(out.local_rotations).all()


def test_ik_with_exact_markers_is_nearly_exact(walks):
    """Plain IK on exact full18 markers puts every joint where it is and turns every joint
    whose rotation the markers pin down as the reference does. Not pinned: the twist of the
    spine and of each collar about its own bone (no marker on them; on the geometric canonical
    body a collar twisted one way and its shoulder the other reach the same marker poses, so
    both show the same large local error), left out of the rotation check."""
    cfg = recon_config("gn", sigma_p=0.002, sigma_r=0.005)
    _, out, _ = reconstruct(walks, cfg, "full18", prior_on=False)
    e = sequence_errors(walks[2], out.local_rotations[0].numpy(), out.root_positions[0].numpy())
    per_joint = e.rot_deg.mean(0)
    print(
        "\n" + ", ".join(f"{n} {v:.1f}" for n, v in zip(canonical.JOINTS, per_joint, strict=True))
    )
    unpinned = {"spine", "spine1", "spine2", "l_collar", "r_collar", "l_shoulder", "r_shoulder"}
    pinned = [i for i, n in enumerate(canonical.JOINTS) if i > 0 and n not in unpinned]
    assert per_joint[pinned].mean() < 1.0
    assert e.pos_cm.mean() < 1.0  # every joint where it is


def test_never_worse_than_the_start_and_within_budget(walks):
    """Bad starts (1 rad off on every joint), small budgets, missing markers: the energy never
    rises, n_iter stays within max_iter, and each problem is independent of its batch."""
    rec, energy, q, c_pos, c_rot, hist = frame_batch(walks, "sparse6", frames=range(5, 85, 5))
    B = q.shape[0]
    q = q + torch.randn(q.shape, generator=torch.Generator().manual_seed(4), dtype=F64)
    w = torch.ones(c_pos.shape[:2], dtype=F64)
    w[0] = 0.0  # nothing seen: only the prior
    w[1, :3] = 0.0
    cfg = recon_config("gn")
    with torch.no_grad():
        e0 = energy(q, c_pos, c_rot, w, hist, rec.priors[1])
    for max_iter in (0, 1, 3, 30, 200):
        res = gn.solve_frame(energy, q, c_pos, c_rot, w, hist, rec.priors[1], cfg, max_iter)
        assert torch.isfinite(res.x).all() and torch.isfinite(res.f).all()
        assert (res.f <= e0 + 1e-12 * e0.abs()).all() and (res.n_iter <= max_iter).all()
        if max_iter == 0:
            assert torch.equal(res.x, q)
    # each problem stops on its own tolerance (here after 4 to ~100 steps)
    assert res.converged.all() and len(set(res.n_iter.tolist())) > 3
    # row b alone gives row b's answer
    one = FrameEnergy(rec, [walks[2].skeleton])
    for b in (0, 2, 7):
        r = slice(b, b + 1)
        alone = gn.solve_frame(
            one, q[r], c_pos[r], c_rot[r], w[r], hist[r], rec.priors[1], cfg, 200
        )
        # (round-off can move a stopping decision by one step, not the answer)
        assert abs(int(alone.n_iter[0]) - int(res.n_iter[b])) <= 1
        assert torch.allclose(alone.x[0], res.x[b], atol=1e-6)
        assert torch.allclose(alone.f[0], res.f[b], rtol=1e-9)
    # plain IK with nothing seen: nothing to do, and nothing breaks
    ik = gn.solve_frame(energy, q, c_pos, c_rot, torch.zeros_like(w), hist, None, cfg, 5)
    assert torch.equal(ik.x, q) and ik.converged.all()
    assert B == 16


def test_gn_config_selects_every_field():
    """conf/recon/gn.yaml names every ReconConfig field and selects the structured solver."""
    raw = yaml.safe_load((config_dir() / "recon" / "gn.yaml").read_text())
    assert set(raw) == {f.name for f in dataclasses.fields(ReconConfig)}
    assert raw["solver"] == "gn"
    assert (config_dir() / "recon" / "gn.yaml").read_text().startswith("# @package recon")
