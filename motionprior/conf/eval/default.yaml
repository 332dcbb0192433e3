# @package eval
folds: 5               # k-fold over takes (eval.group); "loo" = the paper's leave-one-out
max_test_clips: null   # reconstruct at most this many clips per category (spread over rigs)
max_test_seconds: null # crop each held-out clip
batch_size: 64         # sequences reconstructed together
orientations: true     # markers give orientation as well as position
noise_cm: 0.0
noise_deg: 0.0
dropout: 0.0           # fraction of marker samples missing
burst_frames: 1        # ... in bursts of this many frames
seed: 0
figures: true          # per-joint bars, error over time, worst frame, in TensorBoard
video: false           # also one reference-vs-reconstruction animation per fold
save_bvh: false
progress: true
force: false           # rerun even if metrics.json exists
threads: null
group: take            # folds hold out whole takes; "source": whole capture setups (stricter)
min_train_takes: 2     # a fold training on fewer takes marks its cell n/a
skeleton: subject      # subject: the clip's own bones (the paper's oracle); template: a scaled template body;
                       # calibrated: body and tracker mountings calibrated on the clip's first seconds
mount_cm: 0.0          # calibrated: trackers strapped this far off their joints (random directions)
mount_deg: 0.0         # ... and rotated this much on them (random axes), unknown to the solver
calibration_seconds: 2.0  # calibrated: the window the body is calibrated on
tpose: true            # calibrated: the subject also stood in a T-pose once
dry_run: false         # write each job's splits.json and stop (no motion loaded, nothing fitted)
