# motionprior evaluation job: one prior x category x database x markerset.
#   motionprior-eval prior=ppca data=golf data.db=whole markerset=full18
# Sweeps (experiments) live in conf/experiment/; see `make table2`, `make table3`, `make smoke`.
defaults:
  - prior: fa
  - data: walking
  - markerset: sparse6
  - recon: lbfgs
  - eval: default
  - paths: default
  - _self_
  - optional experiment: null

hydra:
  run:
    dir: ${paths.runs}/single/${hydra.job.override_dirname}
  sweep:
    dir: ${paths.runs}/sweep
    subdir: ${hydra.job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        kv_sep: "="
        item_sep: ","
        exclude_keys: [experiment, eval.progress, eval.force, eval.threads, hydra.sweep.dir, paths.runs]
