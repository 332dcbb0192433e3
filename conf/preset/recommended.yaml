# @package _global_
# The recommended configuration: the default of motionprior-reconstruct and motionprior-fit
# (`preset=paper` for the paper's). Chosen on validation takes of capture sources the prior has
# never seen (docs/experiments/unseen_validate.py; docs/results.md "Unseen takes"), never on a
# table's test clips:
prior:
  reg_covar: 0.1        # covariance floor 0.03 -> 0.1 rad^2: broader components, -10% on unseen
                        # sources (K=20 gave as much on one retargeting, +9% on the other)
data:
  db: whole             # every clip of the catalog: a category alone is one or two sources
