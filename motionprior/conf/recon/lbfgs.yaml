# @package recon
# MAP reconstruction (paper sec. 4.2): per frame, L-BFGS (strong Wolfe) on
# E_lik(markers) + E_prior(window), warm-started from the previous frame.
sigma_p: 0.002         # marker position noise, metres (synthetic markers are exact)
sigma_r: 0.005         # marker orientation noise, radians (0.3 deg)
window: 1              # m: previous poses in the prior's window
prior_weight: 1.0
use_orientation: true
solver: batched        # batched (per-problem L-BFGS, batched) | summed | each (references)
max_iter: 20
first_max_iter: 200
first_starts: 64       # cold frames: the usual guess + every prior component mean (up to 63), best kept
history_size: 10
tolerance_grad: 1.0
tolerance_change: 1.0e-3
extrapolate: true
gradient: analytic     # closed-form gradient through FK (autograd: the reference)
damping: 1.0e-3        # gn/lm only
dtype: float64
device: cpu
