# @package _global_
# Error against K (components) and d (latent dimension) per prior, sparse6, walking self db.
#   make sweep-kd   (then motionprior-plot-kd runs/sweep_kd)
# make sweep-kd runs the low-rank priors over K x d and isotropic (which has no d) over K alone.
defaults:
  - override /recon: gn
  - override /markerset: sparse6
hydra:
  mode: MULTIRUN
  sweep:
    dir: ${paths.runs}/sweep_kd
  sweeper:
    params:
      prior: fa,ppca,ksubspaces
      prior.n_components: 5,10,20,50
      prior.latent_dim: 2,5,10
eval:
  max_test_clips: 8
  max_test_seconds: 4.0
  threads: 1
