# @package _global_
# The recommended configuration: the default of motionprior-reconstruct and motionprior-fit
# (`preset=paper` for the paper's). Chosen on validation takes of capture sources the prior has
# never seen and checked on the source-held-out protocol (docs/results.md "Unseen takes"):
data:
  db: whole             # every clip of the catalog: a category alone is one or two sources (golf
                        # on an unseen source has no self database; walking 17.27 -> 16.56 deg)
# Measured and left out: floor 0.1 (sparse6 -2.8%, full18 +25%), K=20 (-10% / +9% on the two
# retargetings), mirroring (+4%), prior weight 0.25-2 (within 2%), sigmas 5 mm / 0.02 (+4%).
