# motionprior-fit: fit one prior on a catalog selection and save it.
#   motionprior-fit prior=ppca data=walking            (self db: that category)
#   motionprior-fit prior=fa data=walking data.db=whole (every clip of the catalog)
defaults:
  - prior: fa
  - data: walking
  - recon: lbfgs        # its `window` sets the prior's window length
  - paths: default
  - _self_
out: ${paths.runs}/priors/${prior.name}-${data.category}-${data.db}
seed: 0
hydra:
  run:
    dir: ${out}
  job:
    chdir: false
