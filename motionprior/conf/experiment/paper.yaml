# @package _global_
# The paper's evaluation: every prior (+ diag, full, none) x category x database x markerset,
# K=50, d=5. Table 2 reads the full18 jobs, Table 3 the sparse6 jobs (and their ratio).
#   motionprior-eval experiment=paper                 (or: make table3)
# Rerunning skips finished jobs (their metrics.json exists): a killed sweep resumes.
defaults:
  - override /prior: fa
  # The MAP estimate by Gauss-Newton: on the same per-frame problems it ends within 0.1 nats of
  # L-BFGS run to convergence, where default L-BFGS (20 iterations) stops ~90 nats short; 6x
  # the throughput (bench/bench_gn.py, docs/results.md). Also the default since; kept explicit.
  - override /recon: gn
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
# Held-out clips: up to 12 per category (spread over rigs), each cropped to its first 4 s; the
# fold protocol is 5-fold (eval.folds=loo for the paper's leave-one-out, ~10x the fits).
eval:
  max_test_clips: 12
  max_test_seconds: 4.0
  threads: 1
