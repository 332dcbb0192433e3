# @package prior
name: diag
n_components: 50
latent_dim: 0  # no latent space: accepted and ignored by build_prior
reg_covar: 1.0e-3     # rad^2 (1.8 deg): see docs/results.md, "covariance floor and marker sigma"
tol: 1.0e-4
max_iter: 100
seed: 0
