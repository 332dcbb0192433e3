# @package paths
runs: runs                      # Hydra outputs (git-ignored)
cache: ${paths.runs}/cache      # canonical motions and fitted priors, keyed by content
