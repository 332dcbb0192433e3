# `motionprior-fit --help` (replaces Hydra's "powered by Hydra" page and config dump)
app_name: motionprior-fit
header: ""
footer: ""
template: |
  motionprior-fit: fit one motion prior on catalog clips and save it.

  Usage: motionprior-fit [option=value ...]       (Hydra overrides; --cfg job prints the config)

  Main options:
    prior=NAME            the mixture: fa (default), ppca, ksubspaces, isotropic, diag, full
    prior.n_components=K  mixture components (default 50)
    prior.latent_dim=d    latent dimension of fa / ppca / ksubspaces (default 5)
    prior.max_iter=N      EM iterations at most (default 100)
    data=CATEGORY         walking (default), jumping, punching, golf
    data.db=self|whole    self: that category's clips; whole: every clip of the catalog
    data.fps=F            rate the clips are resampled to (default 120)
    data.max_windows=N    at most N training windows (random subset; default 60000)
    data.root=DIR         data root holding catalog.csv (default $$MOTIONPRIOR_DATA, else
                          ~/.local/share/motionprior/data)
    data.limit=N          only the first N clips of the selection (a quick try)
    exclude=[A,B]         hold takes out of the fit: take ids (catalog `take`), clip keys or
                          motion files (matched by path or content); every file of a take goes
    paths.runs=DIR        results (default $$MOTIONPRIOR_RUNS, else ~/.local/share/motionprior/runs)
    out=DIR               where to write (default <paths.runs>/priors/<prior>-<category>-<db>)

  Writes prior.pt (self-describing: motionprior.Prior.load; the pose layout is the root tilt +
  the 21 canonical joints, the same in every command), featurizer.json and TensorBoard
  events (tb/) into out, and prints the path. Use the prior with
  `motionprior-reconstruct prior_file=<out>/prior.pt ...` or examples/replay_stream.py --prior.

  Examples:
    motionprior-fit prior=fa data=walking
    motionprior-fit prior=ppca data=golf data.db=whole prior.n_components=20
    motionprior-fit prior=fa data=walking data.max_windows=5000 out=runs/priors/quick

  Print the whole composed config with --cfg job, Hydra's own options with --hydra-help.
