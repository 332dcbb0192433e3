# @package _global_
# Error against marker noise and occlusion, per prior (sparse6, walking, self db):
#   make robustness   (then motionprior-tables runs/robustness --robustness)
# make robustness runs two sweeps into runs/robustness: noise 0-4 with every sample present,
# and 20% / 40% of samples missing without noise (the grid of both would be 5x longer).
# Noise: isotropic position noise (cm) with orientation noise (deg) of the same number; the
# likelihood's sigma_p / sigma_r match it (the MAP estimate under the true noise model).
# Occlusion: the given fraction of samples missing, in bursts of 30 frames (0.25 s).
defaults:
  - override /recon: gn
  - override /markerset: sparse6
hydra:
  mode: MULTIRUN
  sweep:
    dir: ${paths.runs}/robustness
  sweeper:
    params:
      prior: fa,ppca,ksubspaces,isotropic,none
      +noise: 0,1,2,4
      eval.dropout: 0.0
recon:
  sigma_p: ${matched_sigma:${noise},0.002,cm}
  sigma_r: ${matched_sigma:${noise},0.005,deg}
eval:
  noise_cm: ${noise}
  noise_deg: ${noise}
  burst_frames: 30
  max_test_clips: 8
  max_test_seconds: 4.0
  threads: 1
