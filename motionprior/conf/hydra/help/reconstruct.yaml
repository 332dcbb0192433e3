# `motionprior-reconstruct --help` (replaces Hydra's "powered by Hydra" page and config dump)
app_name: motionprior-reconstruct
header: ""
footer: ""
template: |
  motionprior-reconstruct: full-body motion from a few markers, MAP under a motion prior.

  Usage: motionprior-reconstruct input=FILE | markers=FILE [option=value ...]

  The input, exactly one of:
    input=FILE            a motion file (.bvh, .amc): its markers are synthesised, the result scored
    markers=FILE          a marker recording (.csv or .npz; format in the README)
  With markers=:
    reference=FILE        a motion file of the same take, to score against
    skeleton=FILE         a motion file of the subject, for its bone lengths (default: the
                          reference's; else a template body scaled to the markers)
    markers_up=y|z        the recording's up axis (default y)
  The prior:
    prior_file=FILE       a saved prior (motionprior-fit's prior.pt, featurizer.json beside it)
    prior=NAME data=CAT   else fitted (and cached) on that category's catalog clips (default fa,
                          walking); data.db=whole: on every clip; train.limit=N: at most N clips
  Also:
    markerset=sparse6|full18   the markers (default sparse6)
    recon=gn|lbfgs        the solver: Gauss-Newton (default) or L-BFGS
    asf=FILE              the skeleton (.asf) of an .amc input
    max_seconds=S         only the first S seconds
    noise_cm, noise_deg, dropout, burst_frames   corrupt the markers (noise std, missing fraction)
    video=true            also reconstruction.gif
    threads=N             torch threads (default 1)
    out=DIR               where to write (default runs/reconstruct/<date_time>)

  Writes reconstruction.bvh (canonical body), reconstruction_native.bvh (input= on a known rig),
  metrics.json (with a reference) and reconstruction.gif (video=true) into out.

  Examples:
    motionprior-reconstruct input=clip.bvh prior=fa data=walking dropout=0.2 burst_frames=12
    motionprior-reconstruct markers=take.csv prior_file=runs/priors/fa-walking-self/prior.pt
    motionprior-reconstruct markers=take.csv reference=take.bvh max_seconds=2 video=true

  Print the whole composed config with --cfg job, Hydra's own options with --hydra-help.
