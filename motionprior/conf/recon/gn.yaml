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
smooth_weight: 0.0      # w/2 |joint rotvecs - constant-velocity prediction|^2, 1/rad^2
cold_headings: 8       # cold frames: every start also under this many root headings
recover: true          # re-solve frames the health signal calls lost (motionprior/recon/recovery.py)
recover_residual: 0.005  # lost: marker RMS over recover_factor x the running baseline + this (m)
recover_factor: 3.0
recover_jump_deg: 30.0 # lost: a joint turned more than this in one frame
recover_starts: 16     # a recovery solves this many starts (a capped budget) ...
recover_max_iter: 20   # ... with this many iterations each
recover_gain: 1.0       # ... and kept only where its marker residual is under this x the lost one's
recover_every: 10      # at most one recovery per this many frames per sequence
dtype: float64
device: cpu
