# @package _global_
# The recommended configuration: the default of motionprior-reconstruct and motionprior-fit
# (`preset=paper` for the paper's K=50, d=5). Chosen on validation takes of capture sources
# the prior has never seen (docs/experiments/unseen_validate.py; docs/results.md "Unseen
# takes"), never on a table's test clips:
prior:
  n_components: 20      # K=50 -> 20: -10% on unseen sources (fewer, broader components)
data:
  db: whole             # every clip of the catalog (a category alone is one or two sources)
