"""MAP reconstruction of full-body motion from markers (paper sec. 4.2).

For every frame t, with the m previously reconstructed poses fixed:

    q_t* = argmin_q  E_lik(q) + E_prior(q)
    E_lik   = sum_markers w (|p_j(q) - c_j|^2 / 2 sigma_p^2 + |log(R_c,j^T R_j(q))|^2 / 2 sigma_r^2)
    E_prior = -log p([x(q), x_{t-1}, ..., x_{t-m}])

q = [root position (3), root rotation vector (3), rotation vector of every moving joint].
Many sequences are solved together: the per-frame problems of a batch are independent; the
default solver is batched Gauss-Newton (`recon.solvers.gauss_newton`), and the paper's L-BFGS
(`solver="batched"`: `recon.solvers.lbfgs.batched_lbfgs`) gives each exactly what
torch.optim.LBFGS would give it alone. Missing markers (NaN) drop out of E_lik. `prior=None`
is plain IK.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from motionprior.data.skeleton import Skeleton
from motionprior.features import PoseFeaturizer
from motionprior.ops.kinematics import ForwardKinematics
from motionprior.ops.so3 import so3_log
from motionprior.recon.config import ReconConfig
from motionprior.recon.energy import FrameEnergy, GroupedPrior
from motionprior.recon.markers import Markerset
from motionprior.recon.recovery import HealthMonitor, marker_rms, multi_start
from motionprior.recon.rotations import extrapolate, wrap_rotvecs
from motionprior.recon.solvers import lbfgs as optim
from motionprior.recon.solvers import lbfgs_torch
from motionprior.recon.solvers.gauss_newton import small_problem_threads, solve_frame

__all__ = [
    "FrameEnergy",
    "FrameResult",
    "FrameSolver",
    "GroupedPrior",
    "ReconConfig",
    "Reconstruction",
    "Reconstructor",
    "Sequences",
    "sequences_from_markers",
]


@dataclass
class Sequences:
    """A batch of B marker sequences on B canonical skeletons (padded to T frames).

    positions: (B, T, M, 3) metres, NaN where a marker is missing.
    rotations: (B, T, M, 3, 3) or None (position-only markers).
    lengths:   (B,) true number of frames of each sequence.
    """

    skeletons: list[Skeleton]
    positions: torch.Tensor
    rotations: torch.Tensor | None
    lengths: torch.Tensor
    names: list[str] = field(default_factory=list)


@dataclass
class Reconstruction:
    """Per sequence b: local_rotations (B, T, J, 3, 3), root_positions (B, T, 3), pose (B, T, D)."""

    local_rotations: torch.Tensor
    root_positions: torch.Tensor
    pose: torch.Tensor
    lengths: torch.Tensor
    iterations: torch.Tensor  # (B, T) solver iterations per frame
    energy: torch.Tensor  # (B, T) final energy per frame
    frame_seconds: np.ndarray  # (T,) wall time of each frame's solve (all B sequences)
    recovered: torch.Tensor | None = None  # (B, T) frames the recovery re-solved and changed
    lost: torch.Tensor | None = None  # (B, T) frames the health signal called lost


class Reconstructor:
    """Reconstruct canonical-body motions from marker sequences with a prior over pose windows.

    featurizer: which joints move (the unknowns) and what the rest are fixed to.
    prior:      a fitted prior over windows of (window + 1) * featurizer.dim values, or None;
                or a list of them, one per group of sequences (`start(..., groups)`), so that
                sequences with different priors (the folds of an evaluation) share one batch.
    markerset:  the markers the input gives (resolved on the canonical skeleton).
    """

    def __init__(
        self,
        featurizer: PoseFeaturizer,
        prior: nn.Module | list[nn.Module] | None,
        markerset: Markerset,
        skeleton: Skeleton,
        config: ReconConfig | None = None,
    ):
        self.config = config or ReconConfig()
        self.featurizer = featurizer
        self.markerset = markerset
        self.dtype = getattr(torch, self.config.dtype)
        self.device = torch.device(self.config.device)
        self.fk = ForwardKinematics(skeleton).to(self.device)
        self.marker_layer = markerset.resolve(skeleton).to(self.device)
        D = featurizer.dim
        m = self.config.window
        group_priors = [] if prior is None else prior if isinstance(prior, list) else [prior]
        # by_history[g][k]: group g's prior over windows with k previous poses; the first frames
        # (older poses do not exist yet) use its exact marginals
        self.by_history: list[list[nn.Module]] = []
        for p in group_priors:
            p = p.to(self.device)
            n = getattr(p, "n_features", None)
            if n is not None and n != (m + 1) * D:
                raise ValueError(
                    f"prior is over {n} values; windows of {m + 1} poses of {D} need {(m + 1) * D}"
                )
            self.by_history.append([p.marginal(list(range((k + 1) * D))) for k in range(m)] + [p])
        self.group_priors = [h[-1] for h in self.by_history]
        self.prior = self.group_priors[0] if self.group_priors else None
        self.priors: list[nn.Module | None] = (
            self.by_history[0] if self.by_history else [None] * (m + 1)
        )
        self.n_q = 6 + 3 * len(featurizer.moving)

    # -- initial guess -------------------------------------------------------------------------
    def initial_q(self, seq: Sequences) -> torch.Tensor:
        """(B, n_q) starting point for the first frame of `seq` (see `initial_q_from`)."""
        pos0 = seq.positions[:, 0].to(self.device, self.dtype)
        rot0 = None if seq.rotations is None else seq.rotations[:, 0].to(self.device, self.dtype)
        missing = ~torch.isfinite(pos0).all(-1)
        return self.initial_q_from(torch.nan_to_num(pos0), rot0, missing)

    def initial_q_from(
        self,
        pos0: torch.Tensor,
        rot0: torch.Tensor | None,
        missing: torch.Tensor,
        groups: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(B, n_q): root at the pelvis marker (or the markers' centroid), facing as the pelvis
        marker does, joints at the prior's most likely component mean (zero without a prior)."""
        B = pos0.shape[0]
        q = torch.zeros(B, self.n_q, dtype=self.dtype, device=self.device)
        names = self.markerset.names
        seen = (~missing).to(self.dtype).unsqueeze(-1)
        centroid = (pos0 * seen).sum(1) / seen.sum(1).clamp_min(1)
        if "pelvis" in names:
            i = names.index("pelvis")
            q[:, :3] = torch.where(missing[:, i, None], centroid, pos0[:, i])
        else:
            q[:, :3] = centroid
        if rot0 is not None and "pelvis" in names:
            i = names.index("pelvis")
            ok = ~missing[:, i]
            if ok.any():
                q[ok, 3:6] = so3_log(rot0[ok, i])
        if self.group_priors:
            means = torch.stack(
                [p.means[torch.argmax(p.weights)][: self.featurizer.dim] for p in self.group_priors]
            )  # each group's most likely component mean
            g = torch.zeros(B, dtype=torch.long, device=q.device) if groups is None else groups
            q[:, 6:] = means[g, 3:].to(self.dtype)
        return q

    # -- the solve ----------------------------------------------------------------------------
    def start(self, skeletons: list[Skeleton], groups: list[int] | None = None) -> FrameSolver:
        """A FrameSolver for len(skeletons) sequences, to feed one frame at a time."""
        return FrameSolver(self, skeletons, groups)

    def reconstruct(self, seq: Sequences, groups: list[int] | None = None) -> Reconstruction:
        """Reconstruct every frame of every sequence of the batch (row b with prior groups[b])."""
        B, T = seq.positions.shape[:2]
        solver = FrameSolver(self, seq.skeletons, groups)
        q_out = torch.zeros(B, T, self.n_q, dtype=self.dtype, device=self.device)
        pose_out = torch.zeros(B, T, self.featurizer.dim, dtype=self.dtype, device=self.device)
        iters = torch.zeros(B, T, dtype=torch.long)
        e_out = torch.zeros(B, T, dtype=self.dtype)
        recovered = torch.zeros(B, T, dtype=torch.bool)
        lost = torch.zeros(B, T, dtype=torch.bool)
        seconds = np.zeros(T)
        for t in range(T):
            t0 = time.perf_counter()
            rot = None if seq.rotations is None else seq.rotations[:, t]
            step = solver.step(seq.positions[:, t], rot)
            q_out[:, t], pose_out[:, t] = step.q, step.pose
            iters[:, t], e_out[:, t] = step.n_iter, step.energy
            recovered[:, t], lost[:, t] = step.recovered, step.lost
            seconds[t] = time.perf_counter() - t0
        with torch.no_grad():
            local = solver.energy.rotations(q_out.reshape(B * T, -1)).reshape(B, T, -1, 3, 3)
        return Reconstruction(
            local, q_out[..., :3], pose_out, seq.lengths, iters, e_out, seconds, recovered, lost
        )


@dataclass
class FrameResult:
    """One solved frame of B sequences."""

    q: torch.Tensor  # (B, n_q) unknowns
    pose: torch.Tensor  # (B, D) pose vector
    local_rotations: torch.Tensor  # (B, J, 3, 3)
    n_iter: torch.Tensor  # (B,)
    energy: torch.Tensor  # (B,)
    recovered: torch.Tensor  # (B,) bool: re-solved by the recovery, which changed the pose
    lost: torch.Tensor  # (B,) bool: the health signal said lost (before any recovery)


class FrameSolver:
    """Reconstruct B sequences frame by frame: keeps the warm start and the pose history.

    `step(positions (B, M, 3), rotations (B, M, 3, 3) or None)` solves the next frame (NaN
    markers drop out) and returns a FrameResult. The offline `Reconstructor.reconstruct` and
    the streaming API are both this loop.
    """

    def __init__(
        self,
        reconstructor: Reconstructor,
        skeletons: list[Skeleton],
        groups: list[int] | None = None,
    ):
        self.r = reconstructor
        self.energy = FrameEnergy(reconstructor, skeletons)
        self.energy_skeletons = list(skeletons)
        self.B = len(skeletons)
        n_groups = max(1, len(reconstructor.by_history))
        groups = [0] * self.B if groups is None else list(groups)
        if len(groups) != self.B or any(not 0 <= g < n_groups for g in groups):
            raise ValueError(
                f"groups must give each of the {self.B} sequences a prior in 0..{n_groups - 1}"
            )
        self.groups = torch.as_tensor(groups, device=reconstructor.device)
        self.reset()

    def reset(self) -> None:
        r = self.r
        self.t = 0
        self.q_last: torch.Tensor | None = None
        self.q_before: torch.Tensor | None = None
        self.q_healthy: torch.Tensor | None = None  # the last solution the health check passed
        self.poses: list[torch.Tensor] = []  # the last m poses, newest last
        self.max_iter_next = r.config.first_max_iter
        self.health = HealthMonitor(r.config, self.B, r.device, r.dtype)

    def step(self, positions: torch.Tensor, rotations: torch.Tensor | None = None) -> FrameResult:
        """Solve the next frame: positions (B, M, 3), rotations (B, M, 3, 3) or None."""
        # one thread for small frames; Gauss-Newton needs no autograd at all (inference mode:
        # less work per op), L-BFGS differentiates the energy
        gn = self.r.config.solver in ("gn", "lm")
        with small_problem_threads(self.B * self.r.n_q):
            if not gn:
                return self._step(positions, rotations)
            with torch.inference_mode():
                res = self._step(positions, rotations)
        return FrameResult(*(getattr(res, f.name).clone() for f in dataclasses.fields(res)))

    def _step(self, positions: torch.Tensor, rotations: torch.Tensor | None) -> FrameResult:
        r, cfg = self.r, self.r.config
        c_pos = torch.as_tensor(positions).to(r.device, r.dtype)
        missing = ~torch.isfinite(c_pos).all(-1)
        c_rot = None
        if rotations is not None:
            c_rot = torch.as_tensor(rotations).to(r.device, r.dtype)
            missing |= ~torch.isfinite(c_rot).flatten(-2).all(-1)
            c_rot = torch.where(missing[..., None, None], torch.eye(3, dtype=r.dtype), c_rot)
        weight = (~missing).to(r.dtype)
        c_pos = torch.nan_to_num(c_pos)
        k = len(self.poses)
        history = (
            torch.cat(self.poses[::-1], dim=1)
            if k
            else torch.zeros(self.B, 0, dtype=r.dtype, device=r.device)
        )
        prior = None
        if r.by_history:
            prior = GroupedPrior([h[k] for h in r.by_history], self.groups)
        frame = (c_pos, c_rot, weight)
        no = torch.zeros(self.B, dtype=torch.bool)
        lost, recovered = no, no
        if self.q_last is None:
            q = r.initial_q_from(c_pos, c_rot, missing, self.groups)
            if cfg.first_starts > 1 and r.by_history:
                res = multi_start(self, q, frame, history, cfg.first_starts, self.max_iter_next)
            else:
                res = self._solve(self.energy, q, c_pos, c_rot, weight, history, prior)
        else:
            pred = self.q_last if self.q_before is None else extrapolate(self.q_last, self.q_before)
            q = pred.clone() if cfg.extrapolate else self.q_last.clone()  # composed on SO(3)
            target = pred if cfg.smooth_weight > 0 else None
            res = self._solve(self.energy, q, c_pos, c_rot, weight, history, prior, target)
            if cfg.recover and r.by_history:
                res, lost, recovered = self._recover(res, frame, history, prior, missing)
        energy = self.energy
        q_t = wrap_rotvecs(res.x.detach())
        with torch.no_grad():
            local = energy.rotations(q_t)
            pose = energy.pose(q_t, local)
        # no velocity is extrapolated across a recovery's jump
        self.q_before = None if bool(recovered.any()) else self.q_last
        self.q_last = q_t
        healthy = (~lost | recovered).to(q_t.device)
        self.q_healthy = torch.where(healthy[:, None], q_t, self.q_healthy if self.t else q_t)
        self.poses = (self.poses + [pose])[-cfg.window :] if cfg.window else []
        self.max_iter_next = cfg.max_iter
        self.t += 1
        n_iter, f = res.n_iter.cpu(), res.f.detach().cpu()
        return FrameResult(q_t, pose, local, n_iter, f, recovered.cpu(), lost.cpu())

    def _recover(self, res, frame, history, prior, missing):
        """The health check of a solved warm frame and, where it says lost (and no recovery
        ran in the last `recover_every` frames), a capped multi-start re-solve from the
        markers, the last healthy pose, the previous pose and the solution (recon.recovery);
        the lowest true energy is kept where it also explains the markers clearly better.
        Returns (result, lost (B,), recovered (B,))."""
        r, cfg = self.r, self.r.config
        c_pos, c_rot, weight = frame
        x = wrap_rotvecs(res.x.detach())
        lost, resid, _ = self.health.check(x, self.q_last, self.energy, c_pos, weight)
        # the frame's budget holds, recovery included: a recovery gets what the first solve
        # left of max_iter_next (capped by recover_max_iter); a frame with none left tries
        # again on the next one
        left = (self.max_iter_next - res.n_iter.to(lost.device)).clamp_max(cfg.recover_max_iter)
        todo = lost & (self.health.since >= cfg.recover_every) & (left >= 1)
        recovered = torch.zeros_like(lost)
        if bool(todo.any()):
            rows = todo.nonzero()[:, 0]
            sub = FrameSolver(
                r, [self.energy_skeletons[i] for i in rows.tolist()], self.groups[rows].tolist()
            )
            c_rot_r = None if c_rot is None else c_rot[rows]
            q0 = r.initial_q_from(c_pos[rows], c_rot_r, missing[rows], sub.groups)
            alt = multi_start(
                sub,
                q0,
                (c_pos[rows], c_rot_r, weight[rows]),
                history[rows],
                cfg.recover_starts,
                min(cfg.recover_max_iter, int(left[rows].min())),
                extra=[self.q_healthy[rows], self.q_last[rows], x[rows]],
            )
            # compared on the MAP energy itself (no smoothing term: its prediction comes from
            # the frames that may have been lost); and kept only where it also explains the
            # markers better (recover_gain x the residual) or well enough to pass the health
            # check: a lower energy alone can be a prior's preference for another wrong pose
            with torch.no_grad():
                f_now = self.energy(x, c_pos, c_rot, weight, history, prior)[rows]
                alt_x = wrap_rotvecs(alt.x)
                alt_res = marker_rms(sub.energy, alt_x, c_pos[rows], weight[rows])
            fits = (alt_res < cfg.recover_gain * resid[rows]) | ~self.health.residual_lost(
                alt_res, rows
            )
            better = (alt.f < f_now.to(alt.f)) & fits
            take = rows[better]
            if take.numel():
                res = _Picked(res.x.detach().clone(), res.f.detach().clone(), res.n_iter.clone())
                res.x[take] = alt.x[better].to(res.x)
                res.f[take] = alt.f[better].to(res.f)
                res.n_iter[take] += alt.n_iter[better].to(res.n_iter)
                recovered[take] = True
                resid = resid.clone()
                resid[take] = alt_res[better].to(resid)
            self.health.since[rows] = 0
        self.health.update(resid, ~lost | recovered)
        return res, lost, recovered

    def _solve(self, energy, q, c_pos, c_rot, weight, history, prior, target=None):
        """One frame's B problems from q (B, n_q) with the configured solver (target: the
        smoothing term's prediction, or None)."""
        cfg = self.r.config
        if cfg.solver in ("gn", "lm"):
            return solve_frame(
                energy,
                q,
                c_pos,
                c_rot,
                weight,
                history,
                prior,
                cfg,
                self.max_iter_next,
                target=target,
            )

        def objective(x, rows=None):
            return energy(x, c_pos, c_rot, weight, history, prior, rows, target)

        return _solve(
            cfg.solver,
            objective,
            q,
            max_iter=self.max_iter_next,
            history_size=cfg.history_size,
            tolerance_grad=cfg.tolerance_grad,
            tolerance_change=cfg.tolerance_change,
        )


@dataclass
class _Picked:
    """The chosen start's solution, shaped like a solver result: x (B, n_q), f (B,), n_iter."""

    x: torch.Tensor
    f: torch.Tensor
    n_iter: torch.Tensor


def _solve(solver: str, objective, x0: torch.Tensor, **kw):
    """Run one of the L-BFGS variants of recon.solvers.lbfgs on the frame's B problems."""
    solvers = {
        "batched": optim.batched_lbfgs,
        "summed": lbfgs_torch.lbfgs_summed,
        "each": lbfgs_torch.lbfgs_each,
    }
    if solver not in solvers:
        raise ValueError(f"unknown solver {solver!r}; use one of {sorted(solvers)}")
    if solver == "batched" and x0.shape[0] == 1:
        solver = "each"  # one problem: torch.optim.LBFGS itself, same iterates, less bookkeeping
    if solver == "batched":
        kw["row_subset"] = True  # only the problems still running are evaluated
    return solvers[solver](objective, x0, **kw)


def _wrap_rotvecs(q: torch.Tensor) -> torch.Tensor:
    """Keep each rotation vector of q within |theta| <= pi (same rotation, the prior's range)."""
    return wrap_rotvecs(q)


def sequences_from_markers(
    skeletons: list[Skeleton],
    positions: list[np.ndarray],
    rotations: list[np.ndarray] | None,
    names: list[str] | None = None,
) -> Sequences:
    """Pad per-sequence marker arrays ((T_b, M, 3), (T_b, M, 3, 3)) into one Sequences batch."""
    B = len(positions)
    T = max(p.shape[0] for p in positions)
    M = positions[0].shape[1]
    pos = torch.full((B, T, M, 3), float("nan"), dtype=torch.float64)
    rot = (
        None
        if rotations is None
        else torch.full((B, T, M, 3, 3), float("nan"), dtype=torch.float64)
    )
    for b in range(B):
        n = positions[b].shape[0]
        pos[b, :n] = torch.as_tensor(positions[b])
        if rot is not None:
            rot[b, :n] = torch.as_tensor(rotations[b])
    lengths = torch.as_tensor([p.shape[0] for p in positions])
    return Sequences(list(skeletons), pos, rot, lengths, list(names or []))
