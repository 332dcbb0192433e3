"""Batched L-BFGS: B independent problems solved at once, each exactly as torch.optim.LBFGS.

`batched_lbfgs` ports `torch.optim.LBFGS.step` with `line_search_fn="strong_wolfe"` (and its
`_strong_wolfe` / `_cubic_interpolate`) to a masked form over a batch of independent problems.
Every problem keeps its own curvature memory, step, line-search state machine and stopping tests,
so row b of the result is what `torch.optim.LBFGS` gives on problem b alone (up to float
round-off), while the objective is called once per line-search trial for the whole batch.

The paper's solver itself, `torch.optim.LBFGS` (one per problem, or one on the summed
objective), is in `motionprior.recon.solvers.lbfgs_torch`: the references of tests and
benchmarks. The port pays for itself: on 64 real per-frame problems (one frame of 64 held-out
clips, bench/bench_gn.py) it is ~20x faster than torch.optim.LBFGS per problem, with the same
energies to 1e-12.

Objective contract, for all: `objective(x: (B, n)) -> (B,)` where row b of the output
depends only on row b of `x` (problems are independent). Gradients of all problems then come
from a single `torch.autograd.grad(f.sum(), x)`.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from motionprior.recon.solvers.lbfgs_torch import (
    LBFGSResult,
    Objective,
    _check_options,
    _check_values,
    _check_x0,
)

__all__ = ["LBFGSResult", "batched_lbfgs"]


# Constants of torch's _strong_wolfe. Its caller, LBFGS.step, never forwards the user's
# tolerance_change into the line search, so the zoom phase always uses 1e-9.
_C1 = 1e-4
_C2 = 0.9
_LS_TOLERANCE_CHANGE = 1e-9

# Per-problem phase: what the next (or the just received) evaluation is for.
_INIT, _BRACKET, _ZOOM, _STOPPED = 0, 1, 2, 3


def _evaluate(objective: Objective, x: Tensor) -> tuple[Tensor, Tensor]:
    """f (B,) and df/dx (B, n) at x (B, n); one autograd pass for the whole batch."""
    xr = x.detach().requires_grad_(True)
    with torch.enable_grad():
        f = objective(xr)
        _check_values(f, x.shape[0])
        if not f.requires_grad:
            raise ValueError("objective output does not depend differentiably on x")
        # rows are independent, so d(sum f)/dx row b is d f_b / d x_b
        (g,) = torch.autograd.grad(f.sum(), xr)
    return f.detach().to(x.dtype), g.detach()


def _dot(a: Tensor, b: Tensor) -> Tensor:
    """Row-wise dot product: (..., n), (..., n) -> (...)."""
    return (a * b).sum(-1)


def _cubic_interpolate(
    x1: Tensor,
    f1: Tensor,
    g1: Tensor,
    x2: Tensor,
    f2: Tensor,
    g2: Tensor,
    bounds: tuple[Tensor, Tensor] | None = None,
) -> Tensor:
    """torch's `_cubic_interpolate`, row-wise over (B,) tensors.

    Minimiser of the cubic through (x1, f1, g1) and (x2, f2, g2), clamped to `bounds` (default:
    the interval between x1 and x2); the midpoint of the bounds where the cubic has no real
    minimiser. Deviation: where the interpolant is NaN (only possible with non-finite inputs,
    i.e. a failed trial in the bracket), the midpoint is used too, which makes the zoom a
    bisection away from the failed point; torch would return NaN.
    """
    if bounds is None:
        lo, hi = torch.minimum(x1, x2), torch.maximum(x1, x2)
    else:
        lo, hi = bounds
    d1 = g1 + g2 - 3 * (f1 - f2) / (x1 - x2)
    d2_square = d1**2 - g1 * g2
    d2 = d2_square.clamp_min(0).sqrt()
    min_pos = torch.where(
        x1 <= x2,
        x2 - (x2 - x1) * ((g2 + d2 - d1) / (g2 - g1 + 2 * d2)),
        x1 - (x1 - x2) * ((g1 + d2 - d1) / (g1 - g2 + 2 * d2)),
    )
    t = torch.minimum(torch.maximum(min_pos, lo), hi)
    return torch.where((d2_square >= 0) & ~t.isnan(), t, (lo + hi) / 2.0)


class _Solver:
    """State of B L-BFGS runs; `advance` consumes one batched evaluation.

    After each evaluation every running problem moves through the (masked) stages of torch's
    `step` / `_strong_wolfe` until it either asks for its next evaluation (a trial point
    x + t * d) or stops. Each problem passes any stage at most once per evaluation, in the
    order: received-initial / received-bracket / received-zoom -> zoom-loop head -> finish line
    search -> start next iteration (direction, gtd test, line-search set-up).
    """

    def __init__(
        self,
        x0: Tensor,
        max_iter: int,
        max_eval: int,
        tolerance_grad: float,
        tolerance_change: float,
        history_size: int,
        lr: float,
    ):
        B, n = x0.shape
        dev = x0.device
        self.max_iter, self.max_eval, self.lr = max_iter, max_eval, lr
        self.tol_grad, self.tol_change = tolerance_grad, tolerance_change
        # at most max_iter - 1 memory updates happen, so a longer memory could never fill
        self.m = max(1, min(history_size, max_iter))
        z = x0.new_zeros(B)
        zi = torch.zeros(B, dtype=torch.long, device=dev)
        zb = torch.zeros(B, dtype=torch.bool, device=dev)
        self.phase = torch.full((B,), _INIT, dtype=torch.long, device=dev)
        # accepted iterate (during a line search: its starting point, torch's x_init, f, g)
        self.x, self.f, self.g = x0.detach().clone(), z.clone(), torch.zeros_like(x0)
        self.n_iter, self.evals, self.converged = zi.clone(), zi.clone(), zb.clone()
        self.d, self.t, self.H = torch.zeros_like(x0), z.clone(), x0.new_ones(B)
        self.prev_g, self.prev_f = torch.zeros_like(x0), z.clone()
        # curvature memory, slot k = k-th oldest pair of every problem, `hlen` slots in use. Kept
        # as lists of (B, n) tensors: reads are free and writes are small masked selects, where
        # a (B, m, n) buffer would need gather / index_put (slow, and multi-threaded for no gain)
        self.S = [torch.zeros_like(x0) for _ in range(self.m)]
        self.Y = [torch.zeros_like(x0) for _ in range(self.m)]
        self.RO = [z.clone() for _ in range(self.m)]
        self.hlen = zi.clone()
        # line search (torch's _strong_wolfe locals)
        self.gtd0, self.d_norm = z.clone(), z.clone()
        self.ls_iter, self.ls_evals, self.max_ls = zi.clone(), zi.clone(), zi.clone()
        self.t_prev, self.f_prev, self.gtd_prev = z.clone(), z.clone(), z.clone()
        self.g_prev = torch.zeros_like(x0)
        # zoom bracket: two (t, f, g, gtd) points, index of the lower one, flags
        self.bt, self.bf, self.bgtd = x0.new_zeros(B, 2), x0.new_zeros(B, 2), x0.new_zeros(B, 2)
        self.bg = x0.new_zeros(B, 2, n)
        self.low, self.done, self.insuf = zi.clone(), zb.clone(), zb.clone()

    # ---------------------------------------------------------------- helpers
    def trial_points(self) -> Tensor:
        """(B, n) points to evaluate: x + t * d in a line search, x itself otherwise."""
        ls = (self.phase == _BRACKET) | (self.phase == _ZOOM)
        # addcmul(x, t, d) is bit-identical to torch's p.add_(d, alpha=t)
        return torch.where(ls[:, None], torch.addcmul(self.x, self.t[:, None], self.d), self.x)

    def _stop(self, mask: Tensor, converged: bool) -> None:
        self.phase = torch.where(mask, _STOPPED, self.phase)
        self.converged = torch.where(mask, converged, self.converged)

    def _set_bracket(self, mask, p0: tuple, p1: tuple) -> None:
        """bracket := [p0, p1] on `mask` rows; each p is (t, f, g, gtd)."""
        m2 = mask[:, None]
        self.bt = torch.where(m2, torch.stack([p0[0], p1[0]], 1), self.bt)
        self.bf = torch.where(m2, torch.stack([p0[1], p1[1]], 1), self.bf)
        self.bg = torch.where(m2[..., None], torch.stack([p0[2], p1[2]], 1), self.bg)
        self.bgtd = torch.where(m2, torch.stack([p0[3], p1[3]], 1), self.bgtd)

    def _set_slot(self, mask, slot: Tensor, t, f, g, gtd) -> None:
        """bracket[slot] := (t, f, g, gtd) on `mask` rows; slot is (B,) in {0, 1}."""
        sel = mask[:, None] & (torch.arange(2, device=slot.device) == slot[:, None])
        self.bt = torch.where(sel, t[:, None], self.bt)
        self.bf = torch.where(sel, f[:, None], self.bf)
        self.bg = torch.where(sel[..., None], g[:, None, :], self.bg)
        self.bgtd = torch.where(sel, gtd[:, None], self.bgtd)

    def _slot(self, a: Tensor, slot: Tensor) -> Tensor:
        """a[b, slot[b]] for (B, 2) or (B, 2, n) bracket arrays."""
        first = slot == 0
        return torch.where(first if a.dim() == 2 else first[:, None], a[:, 0], a[:, 1])

    def _lower_slot(self) -> Tensor:
        # torch: (0, 1) if bracket_f[0] <= bracket_f[-1] else (1, 0)
        return torch.where(self.bf[:, 0] <= self.bf[:, 1], 0, 1)

    # ---------------------------------------------------------------- stages
    def advance(self, f_new: Tensor, g_new: Tensor) -> None:
        """Consume the evaluation (f_new (B,), g_new (B, n)) at `trial_points()`."""
        no = torch.zeros_like(self.converged)
        bad = ~(f_new.isfinite() & g_new.isfinite().all(-1))
        init = self.phase == _INIT
        bracket = self.phase == _BRACKET
        zoom = self.phase == _ZOOM
        # a non-finite trial is a failed trial: infinitely high, so it fails the Armijo test and
        # becomes the bracket's high end; finite placeholders keep the arithmetic NaN-free
        f_ls = torch.where(bad, math.inf, f_new)
        g_ls = torch.where(bad[:, None], 0.0, g_new)
        gtd_new = _dot(g_ls, self.d)

        start, head = no, no
        if init.any():
            start = self._received_init(init, f_new, g_new, bad)
        if bracket.any():
            head = self._received_bracket(bracket, f_ls, g_ls, gtd_new)
        if zoom.any():
            self._received_zoom(zoom, f_ls, g_ls, gtd_new)
            head = head | zoom
        if head.any():
            finish = self._zoom_head(head)
            if finish.any():
                start = start | self._finish_line_search(finish)
        if start.any():
            self._start_iteration(start)

    def _received_init(self, m: Tensor, f: Tensor, g: Tensor, bad: Tensor) -> Tensor:
        self.f = torch.where(m, f, self.f)
        self.g = torch.where(m[:, None], g, self.g)
        self.evals = torch.where(m, 1, self.evals)
        # deviation: torch would iterate on a NaN start; we stop, unconverged
        self._stop(m & bad, False)
        opt = m & ~bad & (g.abs().amax(-1) <= self.tol_grad)
        self._stop(opt, True)
        go = m & ~bad & ~opt
        if self.max_iter == 0:
            self._stop(go, False)
            return torch.zeros_like(go)
        return go

    def _received_bracket(self, m: Tensor, f_new: Tensor, g_new: Tensor, gtd_new: Tensor) -> Tensor:
        """Bracketing loop of _strong_wolfe; returns rows that move on to the zoom phase."""
        self.ls_evals = self.ls_evals + m
        t, f, gtd = self.t, self.f, self.gtd0
        new = (t, f_new, g_new, gtd_new)
        # loop ran out of trials: bracket = [0, t] (zoom will not run: ls_iter == max_ls)
        out = m & ~(self.ls_iter < self.max_ls)
        self._set_bracket(out, (torch.zeros_like(t), f, self.g, gtd), new)
        mc = m & ~out
        armijo_fail = (f_new > (f + _C1 * t * gtd)) | ((self.ls_iter > 1) & (f_new >= self.f_prev))
        c1 = mc & armijo_fail
        wolfe = mc & ~armijo_fail & (gtd_new.abs() <= -_C2 * gtd)
        c3 = mc & ~armijo_fail & ~wolfe & (gtd_new >= 0)
        grow = mc & ~armijo_fail & ~wolfe & ~c3
        prev = (self.t_prev, self.f_prev, self.g_prev, self.gtd_prev)
        self._set_bracket(c1 | c3, prev, new)
        self._set_bracket(wolfe, new, new)  # one-point bracket [t]
        self.done = self.done | wolfe
        to_zoom = out | c1 | wolfe | c3
        self.low = torch.where(to_zoom, self._lower_slot(), self.low)
        self.insuf = self.insuf & ~to_zoom
        self.phase = torch.where(to_zoom, _ZOOM, self.phase)
        if grow.any():
            # extrapolate: next trial in [t + 0.01 (t - t_prev), 10 t]
            min_step = t + 0.01 * (t - self.t_prev)
            max_step = t * 10
            t_next = _cubic_interpolate(
                self.t_prev, self.f_prev, self.gtd_prev, t, f_new, gtd_new, (min_step, max_step)
            )
            self.t_prev = torch.where(grow, t, self.t_prev)
            self.f_prev = torch.where(grow, f_new, self.f_prev)
            self.g_prev = torch.where(grow[:, None], g_new, self.g_prev)
            self.gtd_prev = torch.where(grow, gtd_new, self.gtd_prev)
            self.t = torch.where(grow, t_next, t)
            self.ls_iter = self.ls_iter + grow
        return to_zoom

    def _received_zoom(self, m: Tensor, f_new: Tensor, g_new: Tensor, gtd_new: Tensor) -> None:
        """Bracket update of _strong_wolfe's zoom loop with the trial just evaluated."""
        self.ls_evals = self.ls_evals + m
        t, low = self.t, self.low
        high = 1 - low
        bt_low, bt_high = self._slot(self.bt, low), self._slot(self.bt, high)
        armijo_fail = (f_new > (self.f + _C1 * t * self.gtd0)) | (f_new >= self._slot(self.bf, low))
        a = m & armijo_fail
        self._set_slot(a, high, t, f_new, g_new, gtd_new)
        self.low = torch.where(a, self._lower_slot(), self.low)
        b = m & ~armijo_fail
        wolfe = b & (gtd_new.abs() <= -_C2 * self.gtd0)
        self.done = self.done | wolfe
        # old high becomes new low's partner where the slope says the minimiser is beyond low
        flip = b & ~wolfe & (gtd_new * (bt_high - bt_low) >= 0)
        self._set_slot(
            flip,
            high,
            bt_low,
            self._slot(self.bf, low),
            self._slot(self.bg, low),
            self._slot(self.bgtd, low),
        )
        self._set_slot(b, low, t, f_new, g_new, gtd_new)

    def _zoom_head(self, m: Tensor) -> Tensor:
        """Zoom-loop test and next trial; returns rows whose line search has ended."""
        bt = self.bt
        stop = m & (
            self.done
            | ~(self.ls_iter < self.max_ls)
            | ((bt[:, 1] - bt[:, 0]).abs() * self.d_norm < _LS_TOLERANCE_CHANGE)
        )
        go = m & ~stop
        if go.any():
            t = _cubic_interpolate(
                bt[:, 0], self.bf[:, 0], self.bgtd[:, 0], bt[:, 1], self.bf[:, 1], self.bgtd[:, 1]
            )
            # safeguard: keep the trial at least 10 % of the bracket away from its ends
            bmax, bmin = torch.maximum(bt[:, 0], bt[:, 1]), torch.minimum(bt[:, 0], bt[:, 1])
            eps = 0.1 * (bmax - bmin)
            near = torch.minimum(bmax - t, t - bmin) < eps
            edge = self.insuf | (t >= bmax) | (t <= bmin)
            moved = torch.where((t - bmax).abs() < (t - bmin).abs(), bmax - eps, bmin + eps)
            t = torch.where(near & edge, moved, t)
            self.insuf = torch.where(go, near & ~edge, self.insuf)
            self.t = torch.where(go, t, self.t)
            self.ls_iter = self.ls_iter + go
            self.phase = torch.where(go, _ZOOM, self.phase)
        return stop

    def _finish_line_search(self, m: Tensor) -> Tensor:
        """Take the line-search step, run torch's end-of-iteration tests; returns rows to go on."""
        low = self.low
        t, f, g = self._slot(self.bt, low), self._slot(self.bf, low), self._slot(self.bg, low)
        m1 = m[:, None]
        self.x = torch.where(m1, torch.addcmul(self.x, t[:, None], self.d), self.x)
        self.t = torch.where(m, t, self.t)
        self.f = torch.where(m, f, self.f)
        self.g = torch.where(m1, g, self.g)
        self.evals = self.evals + torch.where(m, self.ls_evals, 0)
        budget = m & ((self.n_iter == self.max_iter) | (self.evals >= self.max_eval))
        self._stop(budget, False)
        m = m & ~budget
        tol = m & (
            (g.abs().amax(-1) <= self.tol_grad)
            | ((self.d * t[:, None]).abs().amax(-1) <= self.tol_change)
            | ((f - self.prev_f).abs() < self.tol_change)
        )
        self._stop(tol, True)
        return m & ~tol

    def _start_iteration(self, m: Tensor) -> None:
        """New direction from the memory, gtd test, line-search set-up (torch's loop body)."""
        self.n_iter = self.n_iter + m
        first = m & (self.n_iter == 1)
        later = m & (self.n_iter > 1)
        g = self.g
        d = torch.where(first[:, None], -g, self.d)
        if later.any():
            d = torch.where(later[:, None], self._lbfgs_direction(later), d)
        self.d = d
        self.prev_g = torch.where(m[:, None], g, self.prev_g)
        self.prev_f = torch.where(m, self.f, self.prev_f)
        t_first = (1.0 / g.abs().sum(-1)).clamp(max=1.0) * self.lr
        self.t = torch.where(first, t_first, torch.where(later, self.lr, self.t))
        gtd = _dot(g, d)
        # directional derivative below tolerance: converged, before any line search
        flat = m & (gtd > -self.tol_change)
        self._stop(flat, True)
        go = m & ~flat
        self.gtd0 = torch.where(go, gtd, self.gtd0)
        self.d_norm = torch.where(go, d.abs().amax(-1), self.d_norm)
        self.t_prev = torch.where(go, 0.0, self.t_prev)
        self.f_prev = torch.where(go, self.f, self.f_prev)
        self.g_prev = torch.where(go[:, None], g, self.g_prev)
        self.gtd_prev = torch.where(go, gtd, self.gtd_prev)
        self.ls_iter = torch.where(go, 0, self.ls_iter)
        self.ls_evals = torch.where(go, 0, self.ls_evals)
        self.max_ls = torch.where(go, self.max_eval - self.evals, self.max_ls)
        self.done = self.done & ~go
        self.phase = torch.where(go, _BRACKET, self.phase)

    def _lbfgs_direction(self, m: Tensor) -> Tensor:
        """Update the memory with (s, y) where ys > 1e-10, then the two-loop recursion -H g."""
        g = self.g
        y = g - self.prev_g
        s = self.d * self.t[:, None]
        ys = _dot(y, s)
        upd = m & (ys > 1e-10)
        if upd.any():
            full = upd & (self.hlen == self.m)
            if full.any():  # drop the oldest pair of full memories: shift them by one slot
                for k in range(self.m - 1):
                    self.S[k] = torch.where(full[:, None], self.S[k + 1], self.S[k])
                    self.Y[k] = torch.where(full[:, None], self.Y[k + 1], self.Y[k])
                    self.RO[k] = torch.where(full, self.RO[k + 1], self.RO[k])
                self.hlen = self.hlen - full.long()
            # append at slot hlen; one masked write per distinct length (usually one or two)
            for k in torch.where(upd, self.hlen, -1).unique().tolist():
                if k < 0:
                    continue
                w = upd & (self.hlen == k)
                self.Y[k] = torch.where(w[:, None], y, self.Y[k])
                self.S[k] = torch.where(w[:, None], s, self.S[k])
                self.RO[k] = torch.where(w, 1.0 / ys, self.RO[k])
            self.hlen = self.hlen + upd
            self.H = torch.where(upd, ys / _dot(y, y), self.H)
        L = int(torch.where(m, self.hlen, 0).max())
        # slots every problem of m fills need no mask (rows outside m are discarded anyway)
        L_all = int(torch.where(m, self.hlen, L).min())
        S, Y, RO = self.S, self.Y, self.RO
        q = -g
        al: list[Tensor] = [q.new_zeros(q.shape[0])] * L
        for k in range(L - 1, -1, -1):
            al[k] = _dot(S[k], q) * RO[k]
            q_k = torch.addcmul(q, -al[k][:, None], Y[k])
            q = q_k if k < L_all else torch.where((k < self.hlen)[:, None], q_k, q)
        r = q * self.H[:, None]
        for k in range(L):
            be = _dot(Y[k], r) * RO[k]
            r_k = torch.addcmul(r, (al[k] - be)[:, None], S[k])
            r = r_k if k < L_all else torch.where((k < self.hlen)[:, None], r_k, r)
        return r


def batched_lbfgs(
    objective: Objective,
    x0: Tensor,
    *,
    max_iter: int = 20,
    max_eval: int | None = None,
    tolerance_grad: float = 1e-7,
    tolerance_change: float = 1e-9,
    history_size: int = 100,
    lr: float = 1.0,
    line_search_fn: str | None = "strong_wolfe",
    row_subset: bool = False,
) -> LBFGSResult:
    """Minimise B independent problems, each as one `torch.optim.LBFGS(...).step` would.

    With `row_subset=True` the objective is called as `objective(x_rows, rows)` on the problems
    still running only (`rows`: their (R,) batch indices), so problems that stopped early cost
    nothing while a few slow ones finish; the results are the same.

    Args:
        objective: `(B, n) -> (B,)`; row b of the output must depend only on row b of the
            input (the problems are independent), so one `autograd.grad(f.sum(), x)` gives
            every problem's gradient. It is always called on the full (B, n) batch, stopped
            problems included (at their frozen solution; their values are ignored), so an
            objective may hold per-problem data tied to batch positions.
        x0: (B, n) starting points, float32 or float64, any device.
        max_iter, max_eval, tolerance_grad, tolerance_change, history_size, lr: as in
            `torch.optim.LBFGS` (max_eval defaults to max_iter * 5 // 4), applied per problem.
        line_search_fn: only "strong_wolfe" is supported.

    Returns:
        LBFGSResult; row b equals `torch.optim.LBFGS` run alone on problem b (same iterates,
        iteration and evaluation counts), up to float round-off. `converged` follows torch's
        order of tests: an iteration that reaches max_iter (tested first) or max_eval counts as
        budget-stopped even if it also met a tolerance; the gtd test, which torch applies
        before the line search, counts as converged.

    Evaluating the whole batch every call (stopped rows at their frozen x) keeps the batch
    shape fixed, so objectives indexing per-problem data by row need no sub-batching; the
    wasted rows cost little next to the per-call overhead that batching amortises.
    In float32 all of the solver's arithmetic stays in float32, whereas torch keeps the loss
    as a Python float (double); results then agree with torch to float32 round-off only.

    Deviations from torch, only for non-finite values: a line-search trial whose value or
    gradient is NaN/inf counts as a failed trial (value +inf): it fails the sufficient-decrease
    test, becomes the high end of the bracket, and the zoom bisects towards the last good step
    (torch would propagate NaN into the step and the iterate). A problem whose value or gradient
    at x0 is non-finite stops at once (n_iter 0, converged False) instead of iterating on NaN.
    """
    _check_x0(x0)
    if max_eval is None:
        max_eval = max_iter * 5 // 4
    _check_options(max_iter, max_eval, history_size, lr, line_search_fn)
    solver = _Solver(x0, max_iter, max_eval, tolerance_grad, tolerance_change, history_size, lr)
    batch_evals = 0
    with torch.no_grad():
        while bool((running := solver.phase != _STOPPED).any()):
            x = solver.trial_points()
            if row_subset and not bool(running.all()):
                rows = running.nonzero().squeeze(1)
                f_rows, g_rows = _evaluate(lambda xr: objective(xr, rows), x[rows])  # noqa: B023
                # stopped rows keep their last values (the solver never reads them again)
                f, g = solver.f.clone(), torch.zeros_like(x)
                f[rows], g[rows] = f_rows, g_rows
            elif row_subset:
                f, g = _evaluate(lambda xr: objective(xr, None), x)
            else:
                f, g = _evaluate(objective, x)
            batch_evals += 1
            solver.advance(f, g)
    return LBFGSResult(
        x=solver.x,
        f=solver.f,
        n_iter=solver.n_iter,
        n_evals=solver.evals,
        converged=solver.converged,
        batch_evals=batch_evals,
    )
