"""Batched L-BFGS: B=64 independent problems of n=66 unknowns (random convex quadratics plus a
log-cosh term), solved by `batched_lbfgs`, by one torch.optim.LBFGS per problem (`lbfgs_each`,
the exact per-problem answer) and by one torch.optim.LBFGS on the summed objective
(`lbfgs_summed`, which couples the problems), all with torch's defaults (20 iterations,
strong-Wolfe line search)."""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import Tensor

from bench.common import row, timeit
from motionprior.recon.solvers.lbfgs import batched_lbfgs
from motionprior.recon.solvers.lbfgs_torch import lbfgs_each, lbfgs_summed

B, N = 64, 66


class ConvexBatch:
    """f_b(x) = 0.5 x^T A_b x - c_b^T x + sum_i w_bi logcosh(x_i), A_b SPD (n, n)."""

    def __init__(self, batch: int, n: int, seed: int = 0):
        gen = torch.Generator().manual_seed(seed)
        M = torch.randn(batch, n, n, generator=gen, dtype=torch.float64) / math.sqrt(n)
        self.A = M @ M.transpose(1, 2) + 0.1 * torch.eye(n, dtype=torch.float64)
        self.c = torch.randn(batch, n, generator=gen, dtype=torch.float64)
        self.w = torch.rand(batch, n, generator=gen, dtype=torch.float64) + 0.5
        self.x0 = torch.randn(batch, n, generator=gen, dtype=torch.float64)

    def __call__(self, x: Tensor) -> Tensor:
        return self.value(x, slice(None))

    def value(self, x: Tensor, rows: slice) -> Tensor:
        quad = 0.5 * (x * torch.einsum("kij,kj->ki", self.A[rows], x)).sum(-1)
        logcosh = x + torch.nn.functional.softplus(-2 * x) - math.log(2.0)
        return quad - (self.c[rows] * x).sum(-1) + (self.w[rows] * logcosh).sum(-1)

    def row(self, b: int) -> Callable[[Tensor], Tensor]:
        """Problem b alone, on a 1-row batch."""
        return lambda x: self.value(x, slice(b, b + 1))


def main() -> None:
    prob = ConvexBatch(B, N)
    ours = batched_lbfgs(prob, prob.x0)
    each = lbfgs_each(prob, prob.x0, row_objective=prob.row)
    summed = lbfgs_summed(prob, prob.x0)
    print(
        f"  B={B} synthetic problems (random convex quadratic + log-cosh), n={N} unknowns, "
        "float64, max_iter=20, strong Wolfe; wall times: median of 5 runs (lbfgs_each: of 3)"
    )
    print(
        row("objective calls, batched vs each", ours.batch_evals, each.batch_evals, "calls", "each")
    )
    print(row("objective calls, summed", summed.batch_evals, None, "calls"))
    dx_ours = (ours.x - each.x).abs().max().item()
    dx_sum = (summed.x - each.x).abs().max().item()
    df_sum = (summed.f - each.f).abs().max().item()
    print(
        f"  max |x_batched - x_each| {dx_ours:.2e}; counts identical: "
        f"{bool((ours.n_evals == each.n_evals).all() and (ours.n_iter == each.n_iter).all())}"
    )
    print(
        f"  max |x_summed - x_each| {dx_sum:.3e}, max |f_summed - f_each| {df_sum:.3e}, "
        f"sum f: summed {summed.f.sum().item():.6f} vs each {each.f.sum().item():.6f}"
    )
    threads = torch.get_num_threads()
    for nt in sorted({threads, 1}, reverse=True):
        torch.set_num_threads(nt)
        try:
            t_ours = timeit(lambda: batched_lbfgs(prob, prob.x0), repeat=5)
            t_each = timeit(lambda: lbfgs_each(prob, prob.x0, row_objective=prob.row), repeat=3)
            t_sum = timeit(lambda: lbfgs_summed(prob, prob.x0), repeat=5)
        finally:
            torch.set_num_threads(threads)
        print(
            row(f"wall time, batched vs each ({nt} thr)", t_ours * 1e3, t_each * 1e3, "ms", "each")
        )
        print(
            row(
                f"wall time, batched vs summed ({nt} thr)",
                t_ours * 1e3,
                t_sum * 1e3,
                "ms",
                "summed",
            )
        )


if __name__ == "__main__":
    from bench.common import machine

    print(f"machine: {machine()}")
    main()
