# motionprior evaluation job: one prior x category x database x markerset.
#   motionprior-eval prior=ppca data=golf data.db=whole markerset=full18
# Sweeps (experiments) live in conf/experiment/; see `make table2`, `make table3`, `make smoke`.
# A sweep's jobs run side by side with hydra/launcher=joblib (conf/hydra/launcher/), on Slurm
# with hydra/launcher=submitit_slurm.
defaults:
  - prior: fa
  - data: walking
  - markerset: sparse6
  - recon: gn          # Gauss-Newton (recon=lbfgs: the L-BFGS solver)
  - eval: default
  - paths: default
  - _self_
  - optional experiment: null
  - override hydra/help: eval
  - override hydra/job_logging: stdout   # messages on stdout, no empty evaluate.log

hydra:
  run:
    dir: ${paths.runs}/single/${or_default:${hydra.job.override_dirname},defaults}
  sweep:
    dir: ${paths.runs}/sweep
    subdir: ${hydra.job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        kv_sep: "="
        item_sep: ","
        # paths (data.root=/abs/path, ...) would nest folders in the run name: left out
        exclude_keys: [experiment, eval.progress, eval.force, eval.threads, hydra.sweep.dir, hydra.run.dir, paths.runs, paths.cache, data.root, data.catalog, out]
