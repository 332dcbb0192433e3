# @package prior
name: isotropic
n_components: 50
latent_dim: 0  # no latent space: accepted and ignored by build_prior
reg_covar: 1.0e-6
tol: 1.0e-4
max_iter: 100
seed: 0
