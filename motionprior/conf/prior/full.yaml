# @package prior
name: full
n_components: 50
latent_dim: 0  # no latent space: accepted and ignored by build_prior
reg_covar: 3.0e-2     # rad^2: the paper priors' validated floor, not tuned for this family (docs/results.md)
tol: 1.0e-4
max_iter: 100
seed: 0
