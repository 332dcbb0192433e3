# @package prior
name: ppca
n_components: 50
latent_dim: 5
reg_covar: 1.0e-6
tol: 1.0e-4
max_iter: 100
seed: 0
