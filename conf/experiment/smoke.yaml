# @package _global_
# The same pipeline as the paper sweep on a small subset, for CI (`make smoke`): 30 Hz,
# two short clips per category, two folds, tiny mixtures.
defaults:
  - override /prior: fa
hydra:
  mode: MULTIRUN
  sweep:
    dir: ${paths.runs}/smoke
  sweeper:
    params:
      markerset: full18,sparse6
      data: walking,jumping,punching,golf
      data.db: self,whole
      prior: fa,ppca,ksubspaces,isotropic,diag,full,none
data:
  fps: 30
  max_windows: 2000
eval:
  folds: 2
  max_test_clips: 2
  max_test_seconds: 1.0
  figures: true
prior:
  n_components: 3
  max_iter: 8
recon:
  max_iter: 10
  first_max_iter: 50
