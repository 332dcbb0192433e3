# `motionprior-eval --help` (replaces Hydra's "powered by Hydra" page and config dump)
app_name: motionprior-eval
header: ""
footer: ""
template: |
  motionprior-eval: one evaluation job (prior x category x database x markerset) over its folds.

  Usage: motionprior-eval [option=value ...]        one job
         motionprior-eval -m prior=fa,ppca ...      a sweep (Hydra multirun)
         motionprior-eval experiment=paper          the paper's tables (or: make table3)

  Main options:
    prior=NAME            fa (default), ppca, ksubspaces, isotropic, diag, full, none (no prior)
    data=CATEGORY         walking (default), jumping, punching, golf: the clips reconstructed
    data.db=self|whole    the prior trains on that category's other clips, or on every other clip
    markerset=NAME        sparse6 (default: head, pelvis, wrists, ankles) or full18
    recon=gn|lbfgs        the MAP solver: Gauss-Newton (default) or L-BFGS
    eval.folds=k|loo      k-fold over the category's clips (default 5), loo: leave-one-out
    eval.max_test_clips=N reconstruct at most N clips (spread over rigs)
    eval.max_test_seconds=S  crop each held-out clip to S seconds
    eval.noise_cm, eval.dropout, eval.burst_frames   corrupt the markers
    eval.threads=N        torch threads (default: torch's)
    data.root=DIR         data root holding catalog.csv (default $$MOTIONPRIOR_DATA, else
                          ~/.local/share/motionprior/data)
    hydra/launcher=joblib a sweep's jobs side by side (hydra.launcher.n_jobs=2 by default);
                          submitit_slurm: one Slurm job each (conf/hydra/launcher/)

  Writes metrics.json, per_joint.csv, per_clip.csv and TensorBoard events (tb/) into
  runs/single/<overrides>/ (a sweep: hydra.sweep.dir), and prints the error and the folder.
  A finished job (its metrics.json exists) is skipped; eval.force=true reruns it.

  Examples:
    motionprior-eval prior=fa data=golf data.db=whole markerset=sparse6
    motionprior-eval prior=ppca data=walking eval.folds=2 eval.max_test_clips=4
    motionprior-eval experiment=smoke

  Print the whole composed config with --cfg job, Hydra's own options with --hydra-help.
