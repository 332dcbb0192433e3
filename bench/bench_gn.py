"""Gauss-Newton / Levenberg-Marquardt (`recon=gn`) against L-BFGS (`recon.solver=batched`) on a
real clip with sparse6, K=50, d=5 (bench_recon's prior): per-frame latency of one sequence
(median, p95), frames/s with 64 sequences, reconstruction errors, and the final energies of the
same per-frame problems solved by both (and by an L-BFGS run to convergence).

Both solvers minimise the same energy (ReconConfig's defaults, as bench_recon); GN takes only
its solver settings from conf/recon/gn.yaml. The machine may be running other jobs: each
solver reconstructs the clip `REPEAT` times, alternating, and a frame's latency is its fastest.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import roma
import torch
import yaml

from bench.bench_recon import setup
from bench.common import row
from motionprior import gauss_newton
from motionprior.evaluation.metrics import sequence_errors
from motionprior.markers import synthesize_markers
from motionprior.motion import Motion
from motionprior.optim import batched_lbfgs
from motionprior.paths import config_dir
from motionprior.reconstruct import (
    FrameEnergy,
    Reconstruction,
    Reconstructor,
    sequences_from_markers,
)

REPEAT = 3
#: what conf/recon/gn.yaml sets for the solver; the energy (sigmas, window, weight) is shared
SOLVER_FIELDS = (
    "solver",
    "max_iter",
    "first_max_iter",
    "damping",
    "tolerance_change",
    "tolerance_grad",
)


def gn_settings() -> dict:
    """The solver fields of conf/recon/gn.yaml."""
    cfg = yaml.safe_load((config_dir() / "recon" / "gn.yaml").read_text())
    return {k: cfg[k] for k in SOLVER_FIELDS}


def with_solver(rec: Reconstructor, **solver) -> Reconstructor:
    """The same reconstructor (prior, markers, energy) with other solver settings."""
    cfg = dataclasses.replace(rec.config, **solver)
    return Reconstructor(rec.featurizer, rec.prior, rec.markerset, rec.fk.skeleton, cfg)


def rot_error(rec: Reconstructor, ref: Motion, out: Reconstruction, b: int = 0, start: int = 0):
    """Mean rotation error (degrees) over the moving joints of sequence b of `out`, whose
    frames are ref's from `start`."""
    n = int(out.lengths[b])
    e = sequence_errors(
        ref.slice(start, start + n),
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


def main() -> None:
    torch.set_num_threads(1)  # small per-frame problems: one thread avoids scheduling stalls
    lbfgs, ref, ms, info = setup()
    gn = with_solver(lbfgs, **gn_settings())
    n, name = info.get("train_windows", "?"), ref.name.split("/")[-1]
    c = gn.config
    print(f"  prior: fa K=50 d=5 on {n} walking windows; test clip {name} (240 frames); sparse6")
    print(
        f"  gn: max_iter {c.max_iter}, first_max_iter {c.first_max_iter}, damping {c.damping}, "
        f"tolerance_change {c.tolerance_change}, tolerance_grad {c.tolerance_grad}"
    )
    clip = ref.slice(0, 240)
    pos, rot = synthesize_markers(clip, ms)
    one = sequences_from_markers([clip.skeleton], [pos], [rot])
    times: dict[str, list[np.ndarray]] = {"lbfgs": [], "gn": []}
    outs = {}
    for _ in range(REPEAT):
        for key, rec in (("lbfgs", lbfgs), ("gn", gn)):
            outs[key] = rec.reconstruct(one)
            times[key].append(outs[key].frame_seconds[1:] * 1000)  # frame 0 starts cold
    lat = {k: np.min(np.stack(v), axis=0) for k, v in times.items()}
    med = {k: float(np.median(v)) for k, v in lat.items()}
    p95 = {k: float(np.percentile(v, 95)) for k, v in lat.items()}
    print(row("latency, 1 sequence, median (ms/frame)", med["gn"], med["lbfgs"], "ms", "L-BFGS"))
    print(row("latency, 1 sequence, p95 (ms/frame)", p95["gn"], p95["lbfgs"], "ms", "L-BFGS"))
    speedup = med["lbfgs"] / med["gn"]
    print(row("speed-up, 1 sequence (median)", speedup, None, "x") + "   target >= 3x, <= 5 ms")
    err = {k: rot_error(gn, clip, o) for k, o in outs.items()}
    print(row("error, 1 sequence (deg, moving joints)", err["gn"], err["lbfgs"], "deg", "L-BFGS"))
    it = {k: float(o.iterations[0, 1:].float().mean()) for k, o in outs.items()}
    print(row("iterations per frame (after frame 0)", it["gn"], it["lbfgs"], "it", "L-BFGS"))
    print(
        f"  frame 0 (cold): GN {outs['gn'].frame_seconds[0] * 1e3:.0f} ms, "
        f"{int(outs['gn'].iterations[0, 0])} it; L-BFGS {outs['lbfgs'].frame_seconds[0] * 1e3:.0f}"
        f" ms, {int(outs['lbfgs'].iterations[0, 0])} it"
    )
    de = float((outs["gn"].energy[0, 1:] - outs["lbfgs"].energy[0, 1:]).mean())
    print(f"  {'energy GN - L-BFGS per frame, own histories':<44s} {de:>+14.4f} nats")
    e = same_problems(lbfgs, gn, pos, rot, outs["lbfgs"])
    d = e[2] - e[0]
    print(
        f"  {'energy GN - L-BFGS, same problems':<44s} {d.mean():>+14.4f} nats"
        f"   GN lower on {100 * (d < 0).mean():.0f}% of {d.size}"
    )
    d = e[1] - e[2]
    print(
        f"  {'energy L-BFGS (300 it) - GN, same problems':<44s} {d.mean():>+14.4f} nats"
        f"   min {d.min():+.4f}"
    )
    d = e[3] - e[2]
    print(
        f"  {'energy GN mode=dominant - mixture, same':<44s} {d.mean():>+14.4f} nats"
        f"   max |diff| {np.abs(d).max():.1e}"
    )

    B, T = 64, 120
    starts = np.linspace(0, clip.num_frames - T, B).astype(int)
    batch = sequences_from_markers(
        [clip.skeleton] * B, [pos[s : s + T] for s in starts], [rot[s : s + T] for s in starts]
    )
    fps, errs = {}, {}
    for key, rec in (("lbfgs", lbfgs), ("gn", gn)):
        out = rec.reconstruct(batch)
        fps[key] = B * (T - 1) / out.frame_seconds[1:].sum()
        errs[key] = np.mean([rot_error(gn, clip, out, b, int(s)) for b, s in enumerate(starts)])
    label = f"throughput, {B} sequences batched (frames/s)"
    print(row(label, fps["gn"], fps["lbfgs"], "fps", "L-BFGS"))
    label = f"error, {B} sequences (deg, moving joints)"
    print(row(label, float(errs["gn"]), float(errs["lbfgs"]), "deg", "L-BFGS"))


if __name__ == "__main__":
    main()
