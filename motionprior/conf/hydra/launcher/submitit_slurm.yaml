# The paper grid on a Slurm cluster (hydra-submitit-launcher): one Slurm job per sweep point,
# submitted as one job array from the login node, which waits for them.
#   make table3 LAUNCHER=submitit_slurm
#   motionprior-eval experiment=paper hydra/launcher=submitit_slurm \
#       hydra.launcher.partition=cpu hydra.launcher.account=myproject
# The jobs read ../shared/data (MOTIONPRIOR_DATA) and write runs/ and the prior cache
# (paths.cache): both must be on a file system every node sees (the cache's lock files need
# a shared file system with working file locks). A job needs one core and < 4 GB; the
# longest (whole db, full covariance) ~15 min on one core.
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 60
cpus_per_task: 1
gpus_per_node: null
tasks_per_node: 1
mem_gb: 4
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
partition: null       # your cluster's partition (sbatch --partition)
qos: null
comment: null
constraint: null
exclude: null
gres: null
cpus_per_gpu: null
gpus_per_task: null
mem_per_gpu: null
mem_per_cpu: null
account: null         # sbatch --account, where the cluster bills one
signal_delay_s: 120
max_num_timeout: 0    # a timed-out job is not resubmitted (rerunning the sweep resumes it)
additional_parameters: {}
array_parallelism: 256  # jobs of the array running at once
setup: null           # shell lines run before each job, e.g. ["source .venv/bin/activate"]
