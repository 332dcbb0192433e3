# @package paths
# Results: one folder per user, so a command run from any directory finds what it fitted before.
# Default $MOTIONPRIOR_RUNS, else ~/.local/share/motionprior/runs (motionprior.data.paths);
# paths.runs=runs writes under the current directory.
runs: ${mp_runs:}
cache: ${paths.runs}/cache      # canonical motions and fitted priors, keyed by content
