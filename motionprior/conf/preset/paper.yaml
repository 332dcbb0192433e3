# @package _global_
# The paper's configuration (K=50, d=5, every 4th window of the category's own clips, prior
# weight 1): what `make table2` / `make table3` reproduce. `motionprior-reconstruct
# preset=paper ...` gives it to a user; the recommended preset is the default.
