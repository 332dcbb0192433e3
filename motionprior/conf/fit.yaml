# motionprior-fit: fit one prior on a catalog selection and save it.
#   motionprior-fit prior=ppca data=walking            (self db: that category)
#   motionprior-fit prior=fa data=walking data.db=whole (every clip of the catalog)
#   motionprior-fit data=walking 'exclude=[cmu:02_01]'  (hold takes out: take ids, clip keys or files)
defaults:
  - prior: fa
  - data: walking
  - recon: gn           # its `window` sets the prior's window length
  - paths: default
  - preset: recommended   # conf/preset/: recommended (whole catalog) | paper
  - _self_
  - override hydra/help: fit
  - override hydra/job_logging: stdout   # messages on stdout, no empty fit.log
out: ${paths.runs}/priors/${prior.name}-${data.category}-${data.db}
seed: 0
exclude: []             # takes held out of the fit: take ids, clip keys or motion files (whole takes go)
hydra:
  run:
    dir: ${out}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [experiment, eval.progress, eval.force, eval.threads, hydra.sweep.dir, hydra.run.dir, paths.runs, paths.cache, data.root, data.catalog, out]
