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
