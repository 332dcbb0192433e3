"""batched_lbfgs: per-problem equality with torch.optim.LBFGS, coupling of the summed solve,
frozen rows, NaN robustness, dtypes / shapes, and fewer objective calls than one solve per
problem (wall time is bench/bench_lbfgs.py's, never asserted)."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest
import torch
from torch import Tensor

from motionprior.recon.solvers.lbfgs import LBFGSResult, batched_lbfgs
from motionprior.recon.solvers.lbfgs_torch import lbfgs_each, lbfgs_summed

N = 10  # unknowns per problem in the mixed batch (smaller problems pad with a quadratic)


# ----------------------------------------------------------------------------- problems
def _logcosh(z: Tensor) -> Tensor:
    return z + torch.nn.functional.softplus(-2 * z) - math.log(2.0)


def _rotate(r: Tensor, v: Tensor) -> Tensor:
    """Rodrigues: rotate v (k, 3) by rotation vectors r (k, 3)."""
    theta = (r.square().sum(-1, keepdim=True) + 1e-20).sqrt()
    k = r / theta
    cos, sin = theta.cos(), theta.sin()
    kv = (k * v).sum(-1, keepdim=True)
    return v * cos + torch.linalg.cross(k, v) * sin + k * kv * (1 - cos)


class Rosenbrock:
    """a * sum (x_{i+1} - x_i^2)^2 + (1 - x_i)^2 over the first `dim` coordinates, plus
    0.5 |x_rest|^2 on the padding; per-row a (k,) and dim mask (k, N)."""

    def __init__(self, a: Tensor, dims: Tensor):
        self.a, self.dims = a, dims

    def __call__(self, x: Tensor) -> Tensor:
        cols = torch.arange(x.shape[1])
        pair = cols[:-1] < (self.dims[:, None] - 1)  # (k, N-1): terms of the chain
        pad = cols >= self.dims[:, None]
        chain = self.a[:, None] * (x[:, 1:] - x[:, :-1].square()).square()
        chain = chain + (1 - x[:, :-1]).square()
        return (chain * pair).sum(-1) + 0.5 * (x.square() * pad).sum(-1)

    def select(self, rows: Tensor) -> Rosenbrock:
        return Rosenbrock(self.a[rows], self.dims[rows])


class Quadratic:
    """0.5 (x - c)^T A (x - c) with per-row SPD A (k, N, N), centre c (k, N)."""

    def __init__(self, A: Tensor, c: Tensor):
        self.A, self.c = A, c

    def __call__(self, x: Tensor) -> Tensor:
        e = x - self.c
        return 0.5 * (e * torch.einsum("kij,kj->ki", self.A, e)).sum(-1)

    def select(self, rows: Tensor) -> Quadratic:
        return Quadratic(self.A[rows], self.c[rows])


class LogCosh:
    """sum_j w_j logcosh((M x - c)_j) + 0.05 |x|^2, M (k, N, N)."""

    def __init__(self, M: Tensor, c: Tensor, w: Tensor):
        self.M, self.c, self.w = M, c, w

    def __call__(self, x: Tensor) -> Tensor:
        z = torch.einsum("kij,kj->ki", self.M, x) - self.c
        return (self.w * _logcosh(z)).sum(-1) + 0.05 * x.square().sum(-1)

    def select(self, rows: Tensor) -> LogCosh:
        return LogCosh(self.M[rows], self.c[rows], self.w[rows])


class Arm:
    """2-link arm, joints as rotation vectors x[:, :3], x[:, 3:6]: reach `target` (k, 3) with
    the end effector, small pose regulariser; padding coordinates quadratic."""

    def __init__(self, target: Tensor, lengths: Tensor):
        self.target, self.lengths = target, lengths

    def __call__(self, x: Tensor) -> Tensor:
        ex = torch.zeros_like(x[:, :3])
        ex[:, 0] = 1.0
        l1, l2 = self.lengths[:, :1], self.lengths[:, 1:]
        elbow = _rotate(x[:, :3], l1 * ex)
        hand = elbow + _rotate(x[:, :3], _rotate(x[:, 3:6], l2 * ex))
        reach = (hand - self.target).square().sum(-1)
        return reach + 0.01 * x[:, :6].square().sum(-1) + 0.5 * x[:, 6:].square().sum(-1)

    def select(self, rows: Tensor) -> Arm:
        return Arm(self.target[rows], self.lengths[rows])


class Mixed:
    """A batch of heterogeneous problems: groups (rows, batched problem family)."""

    def __init__(self, groups: list[tuple[Tensor, Callable]], batch: int):
        self.groups, self.batch = groups, batch

    def __call__(self, x: Tensor) -> Tensor:
        out = x.new_zeros(x.shape[0])
        for rows, fam in self.groups:
            out = out.index_put((rows,), fam(x[rows]))
        return out

    def row(self, b: int) -> Callable[[Tensor], Tensor]:
        """Problem b alone, on a 1-row batch."""
        for rows, fam in self.groups:
            hit = (rows == b).nonzero()
            if len(hit):
                return fam.select(hit[0])
        raise IndexError(b)


def _spd(k: int, n: int, cond: Tensor, gen: torch.Generator) -> Tensor:
    Q, _ = torch.linalg.qr(torch.randn(k, n, n, generator=gen, dtype=torch.float64))
    lam = cond[:, None] ** torch.linspace(0, 1, n, dtype=torch.float64)
    return Q @ torch.diag_embed(lam) @ Q.transpose(1, 2)


def mixed_batch(dtype: torch.dtype = torch.float64) -> tuple[Mixed, Tensor]:
    """16 different smooth problems of N unknowns and their starting points."""
    gen = torch.Generator().manual_seed(0)
    f64 = torch.float64
    rosen = Rosenbrock(
        torch.tensor([100.0, 10.0, 1.0, 50.0, 100.0, 5.0], dtype=f64),
        torch.tensor([2, 3, 5, 7, 10, 4]),
    )
    quad = Quadratic(
        _spd(4, N, torch.tensor([10.0, 1e2, 1e3, 1e4], dtype=f64), gen),
        torch.randn(4, N, generator=gen, dtype=f64),
    )
    lc = LogCosh(
        torch.randn(3, N, N, generator=gen, dtype=f64),
        3 * torch.randn(3, N, generator=gen, dtype=f64),
        torch.rand(3, N, generator=gen, dtype=f64) + 0.5,
    )
    arm = Arm(
        torch.tensor([[0.5, 1.0, 0.3], [-0.2, 0.4, 1.1], [1.2, -0.5, 0.2]], dtype=f64),
        torch.tensor([[1.0, 0.8], [0.7, 0.7], [1.0, 0.5]], dtype=f64),
    )
    groups = [
        (torch.tensor([0, 3, 6, 9, 12, 15]), rosen),
        (torch.tensor([1, 5, 10, 14]), quad),
        (torch.tensor([2, 8, 13]), lc),
        (torch.tensor([4, 7, 11]), arm),
    ]
    x0 = torch.randn(16, N, generator=gen, dtype=f64)
    x0[[0, 3, 6, 9, 12, 15]] -= 1.0  # Rosenbrock: start far from the minimum at 1
    x0[[4, 7, 11], :6] = 0.5 * x0[[4, 7, 11], :6] + 0.3  # arm: away from the r = 0 kink
    cast = [(r, _cast(fam, dtype)) for r, fam in groups]
    return Mixed(cast, 16), x0.to(dtype)


def _cast(fam, dtype: torch.dtype):
    return type(fam)(*(v.to(dtype) if v.is_floating_point() else v for v in vars(fam).values()))


def assert_same(a: LBFGSResult, b: LBFGSResult, tol: float = 1e-10) -> None:
    assert torch.equal(a.n_iter, b.n_iter), (a.n_iter, b.n_iter)
    assert torch.equal(a.n_evals, b.n_evals), (a.n_evals, b.n_evals)
    assert torch.equal(a.converged, b.converged), (a.converged, b.converged)
    assert (a.x - b.x).abs().max() <= tol, (a.x - b.x).abs().amax(-1)
    assert (a.f - b.f).abs().max() <= tol * (1 + b.f.abs().max()), (a.f - b.f).abs()


# ----------------------------------------------------------------------------- 1. exactness
SETTINGS = [
    {},
    {"max_iter": 5},
    {"history_size": 3},
    {"tolerance_change": 1e-3},
    {"max_iter": 40, "tolerance_grad": 1e-5, "max_eval": 45},
    {"max_iter": 8, "max_eval": 9, "lr": 0.5},
    {"max_iter": 1},  # max_eval 1: the line search gets one trial (max_ls = 0)
    {"lr": 1e-3, "max_iter": 6, "max_eval": 12},  # short steps: extrapolation hits the budget
    {"max_iter": 0},
]


@pytest.mark.parametrize("kw", SETTINGS, ids=lambda kw: ",".join(f"{k}={v}" for k, v in kw.items()))
def test_matches_torch_per_problem(kw: dict) -> None:
    obj, x0 = mixed_batch()
    ours = batched_lbfgs(obj, x0, **kw)
    ref = lbfgs_each(obj, x0, row_objective=obj.row, **kw)
    assert_same(ours, ref)
    assert ours.batch_evals == int(ours.n_evals.max())  # one batched call per trial
    if kw.get("tolerance_change") == 1e-3:
        stopped_early = ours.converged & (ours.n_iter < 20)
        assert stopped_early.any() and (ours.n_iter < ours.n_iter.max()).any()


def test_matches_torch_when_memory_updates_are_skipped() -> None:
    # tiny curvature: y.s <= 1e-10, so torch keeps no (s, y) pair and H_diag stays 1
    gen = torch.Generator().manual_seed(2)
    scale = torch.tensor([1e-12, 3e-11, 1e-4, 1.0], dtype=torch.float64)[:, None]
    c = torch.randn(4, 5, generator=gen, dtype=torch.float64)
    x0 = torch.randn(4, 5, generator=gen, dtype=torch.float64)

    def obj(x: Tensor) -> Tensor:
        return (scale * (x - c).square()).sum(-1)

    kw = {"max_iter": 6, "max_eval": 80, "tolerance_grad": 1e-16, "tolerance_change": 0.0}
    ours = batched_lbfgs(obj, x0, **kw)
    assert_same(ours, lbfgs_each(obj, x0, **kw))
    assert ours.n_iter[0] == 6 and ours.n_evals[0] > 6 * 10  # long extrapolations every iteration


def test_each_default_embedding_matches_row_objective() -> None:
    obj, x0 = mixed_batch()
    fast = lbfgs_each(obj, x0[:4], row_objective=obj.row, max_iter=6)
    sub = Mixed([(r[r < 4], fam.select((r < 4).nonzero()[:, 0])) for r, fam in obj.groups], 4)
    embedded = lbfgs_each(sub, x0[:4], max_iter=6)
    assert_same(embedded, fast, tol=1e-12)


# ----------------------------------------------------------------------------- 2. coupling
def test_summed_solve_couples_problems() -> None:
    obj, x0 = mixed_batch()
    each = lbfgs_each(obj, x0, row_objective=obj.row, max_iter=10)
    summed = lbfgs_summed(obj, x0, max_iter=10)
    ours = batched_lbfgs(obj, x0, max_iter=10)
    dev = (summed.x - each.x).abs().max().item()
    dev_f = (summed.f - each.f).abs().max().item()
    print(
        f"\nmax_iter=10, 16 problems: max |x_summed - x_each| = {dev:.3e}, "
        f"max |f_summed - f_each| = {dev_f:.3e}, "
        f"max |x_batched - x_each| = {(ours.x - each.x).abs().max().item():.3e}"
    )
    assert dev > 1e-3
    assert (ours.x - each.x).abs().max() <= 1e-10


# ----------------------------------------------------------------------------- 3. frozen rows
def test_row_at_minimum_is_frozen() -> None:
    gen = torch.Generator().manual_seed(1)
    A = _spd(5, 6, torch.tensor([5.0, 50.0, 500.0, 5.0, 20.0], dtype=torch.float64), gen)
    c = torch.randn(5, 6, generator=gen, dtype=torch.float64)
    quad = Quadratic(A, c)
    x0 = torch.randn(5, 6, generator=gen, dtype=torch.float64)
    x0[2] = c[2]  # exactly at its minimum: zero gradient
    calls: list[Tensor] = []

    def obj(x: Tensor) -> Tensor:
        calls.append(x[2].detach().clone())
        return quad(x)

    res = batched_lbfgs(obj, x0, max_iter=30)
    assert res.n_iter[2] == 0 and res.n_evals[2] == 1 and res.converged[2]
    assert torch.equal(res.x[2], x0[2])
    assert all(torch.equal(v, x0[2]) for v in calls)  # evaluated, never moved
    assert (res.n_iter[[0, 1, 3, 4]] > 0).all() and res.batch_evals > 1
    assert_same(res, lbfgs_each(quad, x0, row_objective=lambda b: quad.select([b]), max_iter=30))


# ----------------------------------------------------------------------------- 4. NaN robustness
def test_nan_trials_shrink_the_step() -> None:
    # sum(x - a log x): minimum at x = a; the first step (|step|_1 = 1) overshoots to x < 0
    a = torch.tensor([[0.01], [0.05], [1.0], [3.0]], dtype=torch.float64).expand(4, 3)
    x0 = torch.tensor([[0.5], [0.6], [0.2], [2.0]], dtype=torch.float64).expand(4, 3).clone()

    def obj(x: Tensor) -> Tensor:
        return (x - a * x.log()).sum(-1)

    kw = {"max_iter": 50, "tolerance_grad": 1e-10, "tolerance_change": 1e-14}
    res = batched_lbfgs(obj, x0, **kw)
    assert res.x.isfinite().all() and res.f.isfinite().all()
    assert res.converged.all()
    assert ((res.x - a) / a).abs().max() < 1e-5, res.x
    # torch itself steps into x < 0 on the first two problems and never recovers (its line
    # search feeds NaN values into the interpolation); the other two never see a NaN and agree
    ref = lbfgs_each(obj, x0, **kw)
    assert not ((ref.x[:2] - a[:2]).abs() < 1.0).all(-1).any(), ref.x
    assert (res.x[2:] - ref.x[2:]).abs().max() <= 1e-10
    assert torch.equal(res.n_evals[2:], ref.n_evals[2:])
    # a problem starting on a NaN stops at once, the others are unaffected
    x1 = x0.clone()
    x1[1] = -1.0
    res1 = batched_lbfgs(obj, x1, **kw)
    assert res1.n_iter[1] == 0 and not res1.converged[1] and torch.equal(res1.x[1], x1[1])
    assert torch.equal(res1.x[[0, 2, 3]], res.x[[0, 2, 3]])


# ----------------------------------------------------------------------------- 5. dtypes, shapes
def test_float32_converges() -> None:
    obj, x0 = mixed_batch(torch.float32)
    res = batched_lbfgs(obj, x0, max_iter=200, tolerance_grad=1e-4, tolerance_change=1e-7)
    assert res.x.dtype == torch.float32 and res.f.dtype == torch.float32
    ref = batched_lbfgs(*mixed_batch(), max_iter=300, tolerance_grad=1e-9, tolerance_change=0)
    assert res.x.isfinite().all()
    assert ((res.f.double() - ref.f) / (1 + ref.f.abs())).abs().max() < 1e-3


def test_single_problem_batch() -> None:
    obj, x0 = mixed_batch()
    one = obj.row(4)
    res = batched_lbfgs(one, x0[4:5])
    assert res.x.shape == (1, N) and res.f.shape == (1,)
    assert_same(res, lbfgs_each(one, x0[4:5]))


def test_bad_shapes() -> None:
    obj, x0 = mixed_batch()
    with pytest.raises(ValueError):
        batched_lbfgs(obj, x0[0])  # (n,) not (B, n)
    with pytest.raises(ValueError):
        batched_lbfgs(obj, x0[None])  # (1, B, n)
    with pytest.raises(ValueError):
        batched_lbfgs(lambda x: obj(x)[:, None], x0)  # (B, 1) values
    with pytest.raises(ValueError):
        batched_lbfgs(lambda x: obj(x).sum(), x0)  # scalar value
    with pytest.raises(ValueError):
        batched_lbfgs(obj, torch.zeros(3, 4, dtype=torch.long))
    with pytest.raises(ValueError):
        batched_lbfgs(obj, x0, line_search_fn=None)


# ----------------------------------------------------------------------------- 6. batched vs each
class ConvexBatch:
    """B problems 0.5 x^T A x - c^T x + sum w logcosh(x), n unknowns each."""

    def __init__(self, B: int, n: int, seed: int = 0, dtype: torch.dtype = torch.float64):
        gen = torch.Generator().manual_seed(seed)
        M = torch.randn(B, n, n, generator=gen, dtype=torch.float64) / math.sqrt(n)
        self.A = (M @ M.transpose(1, 2) + 0.1 * torch.eye(n, dtype=torch.float64)).to(dtype)
        self.c = torch.randn(B, n, generator=gen, dtype=torch.float64).to(dtype)
        self.w = (torch.rand(B, n, generator=gen, dtype=torch.float64) + 0.5).to(dtype)
        self.x0 = torch.randn(B, n, generator=gen, dtype=torch.float64).to(dtype)

    def __call__(self, x: Tensor) -> Tensor:
        return self.value(x, slice(None))

    def value(self, x: Tensor, rows) -> Tensor:
        Ax = torch.einsum("kij,kj->ki", self.A[rows], x)
        quad = 0.5 * (x * Ax).sum(-1) - (self.c[rows] * x).sum(-1)
        return quad + (self.w[rows] * _logcosh(x)).sum(-1)

    def row(self, b: int) -> Callable[[Tensor], Tensor]:
        return lambda x: self.value(x, slice(b, b + 1))


def test_batched_matches_each_in_fewer_calls() -> None:
    """B=64 problems of n=66: the answers and counts of one LBFGS per problem, in fewer batched
    objective calls (wall time: bench/bench_lbfgs.py, not asserted here)."""
    prob = ConvexBatch(64, 66)
    ours = batched_lbfgs(prob, prob.x0)
    each = lbfgs_each(prob, prob.x0, row_objective=prob.row)
    dx = (ours.x - each.x).abs().max().item()
    print(f"\nB=64, n=66: {ours.batch_evals} batched calls, each {each.batch_evals}; |dx| {dx:.1e}")
    assert ours.batch_evals < each.batch_evals
    # same counts; x to round-off (a last line search in a flat valley may pick the other of
    # two trial steps whose values tie to 1e-14, hence not 1e-10 here)
    assert torch.equal(ours.n_evals, each.n_evals) and torch.equal(ours.n_iter, each.n_iter)
    assert dx <= 1e-8 and (ours.f - each.f).abs().max() <= 1e-10 * (1 + each.f.abs().max())
