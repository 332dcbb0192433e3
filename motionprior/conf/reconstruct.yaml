# motionprior-reconstruct: full-body motion from a few markers, MAP under a motion prior.
#   motionprior-reconstruct input=clip.bvh prior=fa data=walking      (markers from a clip, scored)
#   motionprior-reconstruct input=clip.bvh dropout=0.2 burst_frames=12 noise_cm=0.5 video=true
#   motionprior-reconstruct markers=take.csv prior_file=runs/priors/fa-walking-self/prior.pt \
#       skeleton=subject.bvh
#   motionprior-reconstruct markers=take.npz reference=take.bvh markerset=full18 recon=lbfgs
# Writes into `out`: reconstruction.bvh (canonical body), reconstruction_native.bvh (input= on a
# known rig), metrics.json (when there is a reference), reconstruction.gif (video=true).
defaults:
  - prior: fa
  - data: walking       # without prior_file: the prior is fitted (and cached) on these clips
  - markerset: sparse6
  - recon: gn          # Gauss-Newton, ~4 ms a frame (recon=lbfgs: L-BFGS)
  - paths: default
  - preset: recommended   # conf/preset/: recommended (whole catalog) | paper
  - _self_
  - override hydra/help: reconstruct
  - override hydra/job_logging: stdout   # messages on stdout, no empty reconstruct.log

# -- the input: exactly one of input= and markers=
input: null             # a motion file (.bvh, .amc): markers synthesised from it, result scored
asf: null               # the .asf of an .amc input (default: the catalog's, or the one beside it)
rig_label: null         # conf/rig/<label>.yaml of the motion files (default: catalog's, or detected)
fps: null               # rate of an input= motion (default: the prior's data rate)
markers: null           # a marker recording: .csv, .npz (motionprior/data/io/recording.py), .c3d, .trc
markers_up: null        # up axis of the recording's world, y or z (default: y for .csv/.npz/.trc;
                        # a .c3d's own POINT:X_SCREEN/Y_SCREEN, else z)
markers_units: null     # units of a .c3d/.trc that does not say (default mm)
virtual: null           # with a physical markerset (cmu41, plugin_gait): solve on this virtual
                        # set (sparse6) derived from its rigid clusters, not on the labels
calibration_frames: 120 # physical markerset: calibrate bone lengths + marker offsets on these
                        # first frames (0: none; the template / skeleton= body and set offsets)
calibration_rounds: 4   # ... warm-up alternations of the pose and body steps (then joint steps)
calibration_prior_weight: 0.01  # ... the pose prior's weight while calibrating
reference: null         # with markers=: a motion file of the same take, to score against
skeleton: null          # a motion file of the subject, for its bone lengths (default: input's or
                        # reference's; else a template body scaled to the recorded markers)
max_seconds: null       # reconstruct only the first seconds
orientations: true      # use marker orientations (synthesised; a recording's when it has them)
noise_cm: 0.0           # corrupt the markers: position noise (std, cm)
noise_deg: 0.0          # ... orientation noise (std of the angle, degrees)
dropout: 0.0            # ... fraction of samples removed
burst_frames: 1         # ... in bursts of this many frames
seed: 0

# -- the prior: a saved one, or fitted (and cached in paths.cache) on catalog clips
prior_file: null        # motionprior-fit's prior.pt (featurizer.json beside it)
train:                  # without prior_file: data.category's clips (data.db=self) or all (whole)
  skeleton: null        # only clips of this rig label (a smaller, faster fit)
  limit: null           # at most this many clips
  exclude: []           # clip keys held out; the input's / reference's own clip always is

# -- output
threads: 1              # torch threads: one take is a small problem, more threads only contend
video: false            # also reconstruction.gif (reference vs reconstruction, or with markers)
video_seconds: 10.0     # ... of at most this many seconds
progress: true
out: ${paths.runs}/reconstruct/${now:%Y-%m-%d_%H-%M-%S}
hydra:
  run:
    dir: ${out}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [experiment, eval.progress, eval.force, eval.threads, hydra.sweep.dir, hydra.run.dir, paths.runs, paths.cache, data.root, data.catalog, out]
