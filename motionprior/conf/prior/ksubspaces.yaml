# @package prior
name: ksubspaces
n_components: 50
latent_dim: 5
reg_covar: 3.0e-2     # rad^2 (9.9 deg): best of the four priors on validation takes (docs/results.md)
tol: 1.0e-4
max_iter: 100
seed: 0
