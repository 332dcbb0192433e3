# @package prior
name: isotropic
n_components: 50
latent_dim: 0  # no latent space: accepted and ignored by build_prior
reg_covar: 3.0e-2     # rad^2 (9.9 deg): one floor for the four priors, best on validation takes; isotropic alone prefers 0.1, by 0.2 deg (docs/results.md)
tol: 1.0e-4
max_iter: 100
seed: 0
