# @package _global_
# Error against marker noise and occlusion, per prior (sparse6, walking, self db):
#   make robustness   (then motionprior-tables runs/robustness --robustness)
# Noise: isotropic position noise (cm) with orientation noise (deg) of the same number.
# Occlusion: the given fraction of samples missing, in bursts of 30 frames (0.25 s).
hydra:
  mode: MULTIRUN
  sweep:
    dir: ${paths.runs}/robustness
  sweeper:
    params:
      prior: fa,ppca,ksubspaces,isotropic,none
      +noise: 0,1,2,4
      eval.dropout: 0.0,0.2,0.4
markerset: sparse6
eval:
  noise_cm: ${noise}
  noise_deg: ${noise}
  burst_frames: 30
  max_test_clips: 12
  max_test_seconds: 5.0
