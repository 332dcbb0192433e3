"""Gauss-Newton / Levenberg-Marquardt (`recon=gn`, the tables' solver) against L-BFGS
(`recon=lbfgs`, the default) with the tables' prior on held-out walking clips (bench/heldout.py),
sparse6, one thread: latency of one sequence (median, p95, max over a single pass of every clip),
frames/s with all clips batched (cold frame included, and warm only), reconstruction errors,
and the final energies of the same per-frame problems solved by both (and by an L-BFGS run to
convergence). Both files set the same energy (sigmas, window, weight); only the solver differs.

Then the batched target (issue 14): BATCH_CLIPS (64) distinct held-out walking clips of as many
takes (their own prior, fitted on the remaining walking takes: bench/heldout.py), cold frames
included, two threads, GN, beside the committed figure of the solver before the rewrite and
L-BFGS; and the batched L-BFGS port (`batched_lbfgs`) against torch.optim.LBFGS per problem
(`lbfgs_each`) on the same real per-frame problems (one frame of each of the 64 clips).
"""

from __future__ import annotations

import time

import numpy as np
import roma
import torch

from bench.common import machine, row
from bench.heldout import (
    FRAMES,
    N_CLIPS,
    HeldOut,
    all_sequences,
    batched,
    held_out,
    pct,
    single_pass,
    size_args,
)
from motionprior.data.motion import Motion
from motionprior.evaluation.metrics import sequence_errors
from motionprior.recon.reconstructor import FrameEnergy, Reconstruction, Reconstructor
from motionprior.recon.solvers import gauss_newton
from motionprior.recon.solvers.lbfgs import batched_lbfgs
from motionprior.recon.solvers.lbfgs_torch import lbfgs_each

SOLVERS = ("gn", "lbfgs")
BATCH_CLIPS = 64
#: frames/s of the solver before this rewrite (commit db77ab5, this 2-core Xeon, 16 clips, 2
#: threads, cold frame included: issue 14's brief), the peer of the batched target
BEFORE_FPS = 605.0
#: the previous round: 64 distinct windows of 120 frames, cold frames included (commit 1d91341,
#: issue 23's brief)
PREVIOUS_FPS = 528.0
TARGET_FPS = 10_000.0


def rot_error(rec: Reconstructor, ref: Motion, out: Reconstruction, b: int = 0) -> float:
    """Mean rotation error (degrees) over the 21 joints of sequence b of `out` (ref's)."""
    n = int(out.lengths[b])
    e = sequence_errors(
        ref.slice(0, n),
        out.local_rotations[b, :n].numpy(),
        out.root_positions[b, :n].numpy(),
    )
    return float(e.rot_deg[:, rec.featurizer.moving].mean())


def same_problems(lbfgs: Reconstructor, gn: Reconstructor, pos, rot, out: Reconstruction):
    """Final energies of frames 2.. of one sequence as independent problems, each with the
    history and (extrapolated) warm start of the L-BFGS reconstruction `out`: (4, T-2) for
    L-BFGS with its settings, L-BFGS run to convergence (300 iterations), GN, and GN with the
    prior's GN model made of the dominant component alone (mode="dominant")."""
    T = out.pose.shape[1]
    rv = roma.rotmat_to_rotvec(out.local_rotations[0][:, [0, *lbfgs.featurizer.moving]])
    q = torch.cat([out.root_positions[0], rv.flatten(1)], dim=1)
    start, hist = 2 * q[1:-1] - q[:-2], out.pose[0, 1:-1]
    c_pos, c_rot = torch.as_tensor(pos[2:T]), torch.as_tensor(rot[2:T])
    w = torch.ones(c_pos.shape[:2], dtype=torch.float64)
    energy = FrameEnergy(lbfgs, [lbfgs.fk.skeleton] * (T - 2))
    prior, c = lbfgs.priors[1], lbfgs.config

    def objective(x, rows=None):
        return energy(x, c_pos, c_rot, w, hist, prior, rows)

    out = []
    for max_iter, tol_grad, tol_change in [
        (c.max_iter, c.tolerance_grad, c.tolerance_change),
        (300, 1e-3, 1e-9),
    ]:
        res = batched_lbfgs(
            objective,
            start,
            max_iter=max_iter,
            history_size=c.history_size,
            tolerance_grad=tol_grad,
            tolerance_change=tol_change,
            row_subset=True,
        )
        out.append(res.f)
    for mode in ("mixture", "dominant"):
        g = gauss_newton.solve_frame(
            energy, start, c_pos, c_rot, w, hist, prior, gn.config, gn.config.max_iter, mode
        )
        with torch.no_grad():  # GN accepts steps on exactly FrameEnergy's value
            assert torch.allclose(objective(g.x), g.f, rtol=1e-9, atol=1e-6)
        out.append(g.f)
    return torch.stack(out).numpy()


def mean_error(h: HeldOut, rec: Reconstructor, outs: list[Reconstruction]) -> float:
    """Mean over clips of rot_error; outs: one Reconstruction per clip, or [one batch of all]."""
    if len(outs) == 1 and len(h.clips) > 1:
        return float(np.mean([rot_error(rec, m, outs[0], b) for b, m in enumerate(h.clips)]))
    return float(np.mean([rot_error(rec, m, o) for m, o in zip(h.clips, outs, strict=True)]))


def main(n_clips: int = N_CLIPS, frames: int = FRAMES) -> None:
    torch.set_num_threads(1)  # small per-frame problems: one thread avoids scheduling stalls
    h = held_out(n_clips, frames)
    print(f"  {h.describe()}")
    recs = {k: h.reconstructor(k) for k in SOLVERS}
    for k, r in recs.items():
        c = r.config
        print(
            f"  recon={k}: solver {c.solver}, max_iter {c.max_iter}, first_max_iter "
            f"{c.first_max_iter}, tolerance_change {c.tolerance_change}, tolerance_grad "
            f"{c.tolerance_grad}" + (f", damping {c.damping}" if k == "gn" else "") + "; 1 thread"
        )
    one = {k: single_pass(h, r) for k, r in recs.items()}
    warm = {k: pct(p.warm_ms) for k, p in one.items()}
    n = f"{one['gn'].warm_ms.size} warm frames, 1 pass"
    for stat in ("median", "p95", "max"):
        print(row(f"latency {stat} ({n})", warm["gn"][stat], warm["lbfgs"][stat], "ms", "L-BFGS"))
    cold = {k: pct(p.cold_ms) for k, p in one.items()}
    c = f"{one['gn'].cold_ms.size} clips"
    for stat in ("median", "max"):
        print(
            row(
                f"cold first frame, {stat} of {c}",
                cold["gn"][stat],
                cold["lbfgs"][stat],
                "ms",
                "L-BFGS",
            )
        )
    fps = {k: p.fps for k, p in one.items()}
    print(row("1 sequence, fps (cold frames included)", fps["gn"], fps["lbfgs"], "fps", "L-BFGS"))
    err = {k: mean_error(h, recs[k], one[k].outs) for k in SOLVERS}
    print(row("error, 1 sequence (deg, 21 joints)", err["gn"], err["lbfgs"], "deg", "L-BFGS"))
    it = {
        k: float(torch.cat([o.iterations[0, 1:] for o in p.outs]).float().mean())
        for k, p in one.items()
    }
    print(row("iterations per warm frame", it["gn"], it["lbfgs"], "it", "L-BFGS"))
    de = torch.cat(
        [
            (g.energy[0, 1:] - b.energy[0, 1:])
            for g, b in zip(one["gn"].outs, one["lbfgs"].outs, strict=True)
        ]
    )
    print(f"  {'energy GN - L-BFGS per frame, own histories':<50s} {de.mean():>+12.4f} nats")

    pos, rot = h.markers[0]
    e = same_problems(recs["lbfgs"], recs["gn"], pos, rot, one["lbfgs"].outs[0])
    name = h.clips[0].name.split("/")[-1]
    d = e[2] - e[0]
    print(
        f"  {'energy GN - L-BFGS, same problems':<50s} {d.mean():>+12.4f} nats"
        f"   GN lower on {100 * (d < 0).mean():.0f}% of {d.size} ({name})"
    )
    d = e[1] - e[2]
    print(
        f"  {'energy L-BFGS (300 it) - GN, same problems':<50s} {d.mean():>+12.4f} nats"
        f"   min {d.min():+.4f}"
    )
    d = e[3] - e[2]
    print(
        f"  {'energy GN mode=dominant - mixture, same':<50s} {d.mean():>+12.4f} nats"
        f"   max |diff| {np.abs(d).max():.1e}"
    )

    B = len(h.clips)
    many = {k: batched(h, r) for k, r in recs.items()}
    label = f"{B} clips batched, fps (cold frame included)"
    print(row(label, many["gn"].fps, many["lbfgs"].fps, "fps", "L-BFGS"))
    label = f"{B} clips batched, fps (warm frames only)"
    print(row(label, many["gn"].warm_fps, many["lbfgs"].warm_fps, "fps", "L-BFGS"))
    errs = {k: mean_error(h, recs[k], [m.out]) for k, m in many.items()}
    print(row(f"error, {B} clips batched (deg)", errs["gn"], errs["lbfgs"], "deg", "L-BFGS"))
    batched_target()


def port_vs_each(h: HeldOut, rec: Reconstructor, out: Reconstruction, t: int = 120) -> None:
    """The batched L-BFGS port against torch.optim.LBFGS per problem on the same B real
    problems: frame t of every clip, history and extrapolated start from the GN run `out`."""
    B = len(h.clips)
    rv = roma.rotmat_to_rotvec(out.local_rotations[:, :, [0, *rec.featurizer.moving]])
    q = torch.cat([out.root_positions, rv.flatten(2)], dim=2)  # (B, T, n_q)
    start, hist = 2 * q[:, t - 1] - q[:, t - 2], out.pose[:, t - 1]
    c_pos = torch.as_tensor(np.stack([m[0][t] for m in h.markers]))
    c_rot = torch.as_tensor(np.stack([m[1][t] for m in h.markers]))
    w = torch.ones(c_pos.shape[:2], dtype=torch.float64)
    energy = FrameEnergy(rec, [m.skeleton for m in h.clips])
    c = rec.config

    def objective(x, rows=None):
        return energy(x, c_pos, c_rot, w, hist, rec.priors[1], rows)

    kw = dict(max_iter=c.max_iter, history_size=c.history_size, tolerance_grad=c.tolerance_grad)
    kw["tolerance_change"] = c.tolerance_change
    t0 = time.perf_counter()
    port = batched_lbfgs(objective, start, row_subset=True, **kw)
    t_port = time.perf_counter() - t0
    t0 = time.perf_counter()
    each = lbfgs_each(objective, start, **kw)
    t_each = time.perf_counter() - t0
    label = f"L-BFGS port, {B} problems of frame {t}, fps"
    print(row(label, B / t_port, B / t_each, "fps", "torch.optim.LBFGS each"))
    df = (port.f - each.f).abs().max().item()
    print(f"  {'max |f port - f each|, same problems':<50s} {df:>12.1e} nats")


def batched_target(threads: int = 2) -> None:
    """GN on BATCH_CLIPS distinct held-out clips in one batch, cold frames included."""
    h = held_out(BATCH_CLIPS, FRAMES)
    print(f"  {h.describe()}")
    torch.set_num_threads(threads)
    recs = {k: h.reconstructor(k) for k in SOLVERS}
    recs["gn"].reconstruct(one_sequence_batch(h, 4))  # warm-up: not measured
    many = batched(h, recs["gn"])
    B = len(h.clips)
    label = f"{B} clips batched, GN fps ({threads} threads, cold incl.)"
    print(row(label, many.fps, BEFORE_FPS, "fps", "before (db77ab5, 16 clips)"))
    print(row(label, many.fps, PREVIOUS_FPS, "fps", "previous (1d91341)"))
    print(row(label, many.fps, TARGET_FPS, "fps", "target"))
    print(row(f"{B} clips batched, GN fps (warm frames only)", many.warm_fps, None, "fps"))
    cold = float(many.out.frame_seconds[0]) * 1e3
    print(row(f"{B} clips batched, GN cold first frame", cold, None, "ms"))
    print(
        row(
            f"error, {B} clips batched GN (deg)", mean_error(h, recs["gn"], [many.out]), None, "deg"
        )
    )
    port_vs_each(h, recs["lbfgs"], many.out)
    torch.set_num_threads(1)


def one_sequence_batch(h: HeldOut, frames: int):
    """Every clip's first `frames` frames, one batch."""
    seq = all_sequences(h)
    seq.positions, seq.rotations = seq.positions[:, :frames], seq.rotations[:, :frames]
    return seq


if __name__ == "__main__":
    print(f"machine: {machine()}")
    main(**size_args(__doc__))
