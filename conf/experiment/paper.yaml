# @package _global_
# The paper's evaluation: every prior (+ diag, full, none) x category x database x markerset,
# K=50, d=5. Table 2 reads the full18 jobs, Table 3 the sparse6 jobs (and their ratio).
#   motionprior-eval experiment=paper                 (or: make table3)
# Rerunning skips finished jobs (their metrics.json exists): a killed sweep resumes.
defaults:
  - override /prior: fa
hydra:
  mode: MULTIRUN
  sweep:
    dir: ${paths.runs}/paper
  sweeper:
    params:
      markerset: full18,sparse6
      data: walking,jumping,punching,golf
      data.db: self,whole
      prior: fa,ppca,ksubspaces,isotropic,diag,full,none
