# Parallel jobs on this machine (hydra-joblib-launcher), e.g.
#   motionprior-eval experiment=paper hydra/launcher=joblib          (make table3)
#   motionprior-eval experiment=paper hydra/launcher=joblib hydra.launcher.n_jobs=8
# Each job is a process of its own (loky); eval.threads=1 (conf/experiment/paper.yaml) keeps
# it to one torch thread, so n_jobs is the number of cores used. Jobs that need the same
# fitted prior share it: the prior cache fits it once, under a lock file, and the others wait.
# (The plugin's own config of this name, with these defaults but n_jobs: -1, all cores.)
_target_: hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher
n_jobs: 2
backend: null
prefer: processes
require: null
verbose: 0
timeout: null
pre_dispatch: 2*n_jobs
batch_size: auto
temp_folder: null
max_nbytes: null
mmap_mode: r
