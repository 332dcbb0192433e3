# @package _global_
# Error against K (components) and d (latent dimension) per prior, sparse6, walking self db.
#   make sweep-kd   (then motionprior-plot-kd runs/sweep_kd)
hydra:
  mode: MULTIRUN
  sweep:
    dir: ${paths.runs}/sweep_kd
  sweeper:
    params:
      prior: fa,ppca,ksubspaces,isotropic
      prior.n_components: 5,10,20,50
      prior.latent_dim: 2,5,10
markerset: sparse6
eval:
  max_test_clips: 12
  max_test_seconds: 5.0
