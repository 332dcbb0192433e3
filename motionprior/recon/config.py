"""Reconstruction settings (conf/recon/*.yaml): the energy's and the solver's.

`ReconConfig`'s defaults are the one source of the solver's defaults: conf/recon/gn.yaml (the
commands' default group) holds the same values, checked equal by tests/test_recon_config.py;
conf/recon/lbfgs.yaml overrides only its solver's budget.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class ReconConfig:
    """Solver settings (conf/recon/*.yaml)."""

    sigma_p: float = 0.002  # marker position noise, metres
    sigma_r: float = 0.005  # marker orientation noise, radians
    window: int = 1  # m: previous poses in the prior's window
    prior_weight: float = 1.0
    use_orientation: bool = True
    solver: str = "gn"  # gn | lm (recon.solvers.gauss_newton) | batched | each (L-BFGS)
    max_iter: int = 10  # trial steps per frame (warm frames converge in 1-2)
    first_max_iter: int = 50  # the first frame starts cold
    first_starts: int = 64  # cold frames: solve from this many starts (prior means), keep the best
    history_size: int = 10
    tolerance_grad: float = 1e-2  # stop where max |dE/dq| falls under this
    tolerance_change: float = 0.1  # nats: stop once a step gains or mispredicts less
    extrapolate: bool = True  # warm start at q_{t-1} + (q_{t-1} - q_{t-2})
    gradient: str = "analytic"  # analytic (closed form through FK) | autograd (reference)
    damping: float = 1e-3  # gn/lm: initial Levenberg-Marquardt damping
    smooth_weight: float = 0.0  # w / 2 |joint rotvecs - constant-velocity prediction|^2 (1/rad^2)
    cold_headings: int = 8  # cold frames: every start also under this many root headings
    recover: bool = True  # re-solve frames the health signal calls lost (recon.recovery)
    recover_residual: float = 0.005  # lost: marker RMS over factor x baseline + this, metres
    recover_factor: float = 3.0  # ... times the sequence's running healthy residual
    recover_jump_deg: float = 30.0  # lost: a joint turned more than this in one frame
    recover_starts: int = 16  # a recovery solves this many starts (a capped budget)
    recover_max_iter: int = 20  # ... with this many iterations each
    recover_gain: float = 1.0  # a recovery is kept only if its marker residual is under this x
    recover_every: int = 10  # at most one recovery per this many frames per sequence
    dtype: str = "float64"
    device: str = "cpu"
