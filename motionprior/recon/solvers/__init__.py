"""Per-frame MAP solvers: structured Gauss-Newton (`gauss_newton`) and batched L-BFGS (`lbfgs`)."""
