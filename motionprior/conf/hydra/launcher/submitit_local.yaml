# The Slurm launcher's code path on this machine (hydra-submitit-launcher's LocalExecutor):
# each job a process of its own, submitted, waited for and its result pickled back as on a
# cluster; what CI runs (tests/test_launchers.py) to test the submitit path without Slurm.
#   motionprior-eval experiment=smoke hydra/launcher=submitit_local
# Jobs' logs and pickles go to <sweep dir>/.submitit/<job id>/. The local executor starts all
# the jobs it is given at once: for a large sweep cap them with hydra.sweeper.max_batch_size=2
# (make smoke LAUNCHER=submitit_local does, JOBS=2).
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 60       # per job; the paper's longest jobs (whole db, full prior) take ~15 min
cpus_per_task: 1      # one torch thread per job (eval.threads=1)
gpus_per_node: 0
tasks_per_node: 1
mem_gb: 4
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
