# @package recon
# MAP reconstruction (paper sec. 4.2) with the structured solver of motionprior/recon/solvers/gauss_newton.py:
# per frame, batched Levenberg-Marquardt on E_lik(markers) + E_prior(window) -- analytic marker
# Jacobians (plus the positions' exact second-order term), the prior as responsibility-weighted
# Gaussian least squares, steps accepted on the true energy -- warm-started from the previous
# frame. Same energy as recon=lbfgs (keep the first five fields equal to lbfgs.yaml's).
# Every value here is ReconConfig's default (motionprior/recon/config.py, the one source of the
# solver's defaults); tests/test_recon_config.py checks they are equal.
sigma_p: 0.002         # marker position noise, metres (synthetic markers are exact)
sigma_r: 0.005         # marker orientation noise, radians (0.3 deg)
window: 1              # m: previous poses in the prior's window
prior_weight: 1.0
use_orientation: true
solver: gn             # gn | lm (the same solver) | batched | summed | each (L-BFGS)
max_iter: 10           # trial steps per frame (warm frames converge in 1-2)
first_max_iter: 50     # the first frame starts cold
first_starts: 64       # cold frames: the usual guess + every prior component mean (up to 63), best kept
history_size: 10       # L-BFGS only
tolerance_grad: 1.0e-2 # stop where max |dE/dq| falls under this
tolerance_change: 0.1   # nats: stop once a step gains or mispredicts less (1 posterior sd: 0.5)
extrapolate: true
gradient: analytic     # L-BFGS only (gn builds its own Jacobians)
damping: 1.0e-3        # initial Levenberg-Marquardt lambda (times diag of the GN matrix)
dtype: float64
device: cpu
