# `motionprior-reconstruct --help` (replaces Hydra's "powered by Hydra" page and config dump)
app_name: motionprior-reconstruct
header: ""
footer: ""
template: |
  motionprior-reconstruct: full-body motion from a few markers, MAP under a motion prior.

  Usage: motionprior-reconstruct input=FILE | markers=FILE [option=value ...]

  The input, exactly one of:
    input=FILE            a motion file (.bvh, .amc): its markers are synthesised, the result scored
    markers=FILE          a marker recording: .csv or .npz (motionprior's layout), .c3d or .trc
  With markers=:
    reference=FILE        a motion file of the same take, to score against
    skeleton=FILE         a motion file of the subject, for its bone lengths (default: the
                          reference's; else a template body scaled to the markers)
    markers_up=y|z        the recording's up axis (default y; a .c3d's own, else z)
    markers_units=m|cm|mm units of a .c3d/.trc that does not say (default mm)
  The markers:
    markerset=NAME        sparse6 (default: head, pelvis, wrists, ankles; wants orientations),
                          full18, or a physical set of skin markers: cmu41, plugin_gait
    virtual=sparse6       with a physical set: solve on the virtual markers its clusters give
    calibration_frames=N  with a physical set: calibrate bone lengths and marker offsets on the
                          first N frames (default 120; 0: none)
    orientations=false    ignore the markers' orientations
  The prior:
    prior_file=FILE       a saved prior (motionprior-fit's prior.pt)
    prior=NAME data=CAT   else fitted (and cached) on that category's catalog clips (default fa,
                          walking); data.db=self|whole; train.limit=N: at most N clips
    preset=recommended|paper   the defaults (recommended: data.db=whole; paper: the paper's)
  Also:
    recon=gn|lbfgs        the solver: Gauss-Newton (default) or L-BFGS
    asf=FILE              the skeleton (.asf) of an .amc input
    max_seconds=S         only the first S seconds
    noise_cm, noise_deg, dropout, burst_frames   corrupt the markers (noise std, missing fraction)
    video=true            also reconstruction.gif
    threads=N             torch threads (default 1)
    data.root=DIR         the data (catalog.csv; default $$MOTIONPRIOR_DATA, else
                          ~/.local/share/motionprior/data)
    paths.runs=DIR        results (default $$MOTIONPRIOR_RUNS, else ~/.local/share/motionprior/runs)
    out=DIR               where to write (default <paths.runs>/reconstruct/<date_time>)

  Writes reconstruction.bvh (canonical body), reconstruction_native.bvh (input= on a known rig),
  metrics.json (with a reference) and reconstruction.gif (video=true) into out.

  Examples:
    motionprior-reconstruct input=clip.bvh prior=fa data=walking dropout=0.2 burst_frames=12
    motionprior-reconstruct markers=take.csv prior_file=<paths.runs>/priors/fa-walking-whole/prior.pt
    motionprior-reconstruct markers=take.c3d markerset=cmu41 virtual=sparse6
    motionprior-reconstruct markers=take.trc markerset=plugin_gait reference=take.bvh video=true

  Print the whole composed config with --cfg job, Hydra's own options with --hydra-help.
