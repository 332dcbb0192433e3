# @package _global_
# The same pipeline as the paper sweep on a small subset, for CI (`make smoke`): 30 Hz, one
# half-second clip per category, one fold, tiny mixtures; diag and full are left to their
# own tests (tests/test_priors_*) to keep CI short.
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
      prior: fa,ppca,ksubspaces,isotropic,none
data:
  fps: 30
  max_windows: 1000
eval:
  folds: 1
  max_test_clips: 1
  max_test_seconds: 0.5
  figures: true
prior:
  n_components: 2
  max_iter: 5
recon:
  max_iter: 5
  first_max_iter: 20
