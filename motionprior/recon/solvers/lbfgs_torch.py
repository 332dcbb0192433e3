"""The paper's solver, torch.optim.LBFGS (strong Wolfe), on B independent problems: one optimiser
per problem (`lbfgs_each`, the exact per-problem answer `batched_lbfgs` reproduces) or one on the
summed objective (`lbfgs_summed`, which couples the problems). Same objective contract as
`motionprior.recon.solvers.lbfgs` (the batched port), whose result type and checks are here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

__all__ = ["LBFGSResult", "Objective", "lbfgs_each", "lbfgs_summed"]

Objective = Callable[[Tensor], Tensor]


@dataclass
class LBFGSResult:
    """Per-problem outcome of a batched L-BFGS solve.

    x: (B, n) solutions; f: (B,) objective values at x; n_iter: (B,) iterations run;
    n_evals: (B,) objective evaluations used (torch's `func_evals`, initial one included);
    converged: (B,) True where the problem stopped on a tolerance (gradient, step, value or
    directional derivative), False where it stopped on max_iter / max_eval (or on a non-finite
    starting value); batch_evals: number of calls of the (batched) objective.
    """

    x: Tensor
    f: Tensor
    n_iter: Tensor
    n_evals: Tensor
    converged: Tensor
    batch_evals: int


def _check_x0(x0: Tensor) -> None:
    if not isinstance(x0, Tensor) or x0.dim() != 2 or x0.shape[0] < 1 or x0.shape[1] < 1:
        shape = tuple(x0.shape) if isinstance(x0, Tensor) else type(x0).__name__
        raise ValueError(f"x0 must be a (B, n) tensor with B, n >= 1, got {shape}")
    if not x0.dtype.is_floating_point:
        raise ValueError(f"x0 must be floating point, got {x0.dtype}")


def _check_options(
    max_iter: int, max_eval: int, history_size: int, lr: float, line_search_fn: str | None
) -> None:
    if line_search_fn != "strong_wolfe":
        raise ValueError(f"only line_search_fn='strong_wolfe' is supported, got {line_search_fn!r}")
    if max_iter < 0:
        raise ValueError(f"max_iter must be >= 0, got {max_iter}")
    if max_iter >= 1 and max_eval < 1:  # torch's line search fails with an unbound bracket
        raise ValueError(f"max_eval must be >= 1, got {max_eval}")
    if history_size < 1:
        raise ValueError(f"history_size must be >= 1, got {history_size}")
    if not lr >= 0.0:
        raise ValueError(f"lr must be >= 0, got {lr}")


def _check_values(f: Tensor, batch: int) -> None:
    if not isinstance(f, Tensor) or f.shape != (batch,):
        shape = tuple(f.shape) if isinstance(f, Tensor) else type(f).__name__
        raise ValueError(
            f"objective must return a ({batch},) tensor of per-problem values, got {shape}"
        )


def _torch_solve(
    closure_fn: Callable[[Tensor], Tensor], p: Tensor, kw: dict
) -> tuple[Tensor, int, int, bool, int]:
    """Run one torch.optim.LBFGS step on parameter p; returns (values at the solution, n_iter,
    func_evals, converged, closure calls). `closure_fn(p)` gives the per-row values."""
    opt = torch.optim.LBFGS([p], **kw)
    records: list[tuple[Tensor, Tensor]] = []
    g0: list[Tensor] = []

    def closure() -> Tensor:
        opt.zero_grad()
        vals = closure_fn(p)
        loss = vals.sum()
        loss.backward()
        if not g0:
            g0.append(p.grad.detach().clone())
        records.append((p.detach().clone(), vals.detach()))
        return loss

    opt.step(closure)
    state = opt.state[p]
    n_iter, evals = int(state.get("n_iter", 0)), int(state["func_evals"])
    converged = _torch_stopped_on_tolerance(state, g0[0], n_iter, evals, kw)
    # the solution is one of the evaluated points (bit-identical: same x + t*d arithmetic)
    xf = p.detach()
    for xr, vals in reversed(records):
        if torch.equal(xr, xf):
            return vals, n_iter, evals, converged, len(records)
    with torch.no_grad():
        return closure_fn(p).detach(), n_iter, evals, converged, len(records) + 1


def _torch_stopped_on_tolerance(state: dict, g0: Tensor, n_iter: int, evals: int, kw) -> bool:
    """Why did torch's step stop? Re-derives its test order from the state it leaves behind."""
    if n_iter == 0:  # initial optimality test, or max_iter == 0
        return bool(g0.abs().max() <= kw["tolerance_grad"])
    # the last iteration's gtd, as torch computed it, from prev_flat_grad and d
    if state["prev_flat_grad"].dot(state["d"]) > -kw["tolerance_change"]:
        return True
    return not (n_iter == kw["max_iter"] or evals >= kw["max_eval"])


def _torch_kwargs(
    max_iter: int,
    max_eval: int | None,
    tolerance_grad: float,
    tolerance_change: float,
    history_size: int,
    lr: float,
    line_search_fn: str | None,
) -> dict:
    max_eval = max_iter * 5 // 4 if max_eval is None else max_eval
    _check_options(max_iter, max_eval, history_size, lr, line_search_fn)
    return dict(
        lr=lr,
        max_iter=max_iter,
        max_eval=max_eval,
        tolerance_grad=tolerance_grad,
        tolerance_change=tolerance_change,
        history_size=history_size,
        line_search_fn=line_search_fn,
    )


def lbfgs_each(
    objective: Objective,
    x0: Tensor,
    *,
    row_objective: Callable[[int], Objective] | None = None,
    max_iter: int = 20,
    max_eval: int | None = None,
    tolerance_grad: float = 1e-7,
    tolerance_change: float = 1e-9,
    history_size: int = 100,
    lr: float = 1.0,
    line_search_fn: str | None = "strong_wolfe",
) -> LBFGSResult:
    """Reference: one `torch.optim.LBFGS` per problem, solved one after another.

    Problem b is evaluated on a 1-row batch: `row_objective(b)((1, n)) -> (1,)` when given
    (the fast path, e.g. the objective restricted to problem b's data). Without it, the 1-row
    batch is embedded at row b of x0 and `objective` is called on the full (B, n) batch, which
    is always valid under the row-independence contract but costs a full batch per call.
    `batch_evals` counts objective calls (the sum of `n_evals`).
    """
    _check_x0(x0)
    kw = _torch_kwargs(
        max_iter, max_eval, tolerance_grad, tolerance_change, history_size, lr, line_search_fn
    )
    B = x0.shape[0]
    base = x0.detach()
    xs, fs, its, evs, convs, calls = [], [], [], [], [], 0
    for b in range(B):
        if row_objective is not None:
            fn = row_objective(b)

            def values(p: Tensor, fn: Objective = fn) -> Tensor:
                out = fn(p[None])
                _check_values(out, 1)
                return out

        else:

            def values(p: Tensor, b: int = b) -> Tensor:
                out = objective(torch.cat([base[:b], p[None], base[b + 1 :]]))
                _check_values(out, B)
                return out[b : b + 1]

        p = base[b].clone().requires_grad_(True)
        vals, n_iter, evals, conv, n_calls = _torch_solve(values, p, kw)
        xs.append(p.detach())
        fs.append(vals[0].to(x0.dtype))
        its.append(n_iter)
        evs.append(evals)
        convs.append(conv)
        calls += n_calls
    dev = x0.device
    return LBFGSResult(
        x=torch.stack(xs),
        f=torch.stack(fs),
        n_iter=torch.tensor(its, device=dev),
        n_evals=torch.tensor(evs, device=dev),
        converged=torch.tensor(convs, device=dev),
        batch_evals=calls,
    )


def lbfgs_summed(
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
) -> LBFGSResult:
    """Reference: one `torch.optim.LBFGS` on `objective(x).sum()` over all (B, n) unknowns.

    This couples the problems (shared step, memory and stopping test); n_iter, n_evals and
    converged are the shared run's, repeated for every row; f is per-row at the solution.
    """
    _check_x0(x0)
    kw = _torch_kwargs(
        max_iter, max_eval, tolerance_grad, tolerance_change, history_size, lr, line_search_fn
    )
    B = x0.shape[0]

    def values(p: Tensor) -> Tensor:
        out = objective(p)
        _check_values(out, B)
        return out

    p = x0.detach().clone().requires_grad_(True)
    vals, n_iter, evals, conv, calls = _torch_solve(values, p, kw)
    dev = x0.device
    return LBFGSResult(
        x=p.detach(),
        f=vals.to(x0.dtype),
        n_iter=torch.full((B,), n_iter, device=dev),
        n_evals=torch.full((B,), evals, device=dev),
        converged=torch.full((B,), conv, device=dev),
        batch_evals=calls,
    )
