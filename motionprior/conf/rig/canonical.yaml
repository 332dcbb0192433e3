# The canonical body itself (motionprior/data/canonical.py): what reconstruction.bvh and the
# evaluation's BVHs are written on (save_bvh: centimetres), so that they read back as inputs.
# Every joint maps to itself (the automatic map finds the same from the names).
name: canonical
units: cm             # save_bvh's default
up: y
detect: [pelvis, l_hip, r_hip, spine, spine1, spine2, l_collar, r_collar, l_toe, r_toe]
joints:
  pelvis: pelvis
  l_hip: l_hip
  l_knee: l_knee
  l_ankle: l_ankle
  l_toe: l_toe
  r_hip: r_hip
  r_knee: r_knee
  r_ankle: r_ankle
  r_toe: r_toe
  spine: spine
  spine1: spine1
  spine2: spine2
  neck: neck
  head: head
  l_collar: l_collar
  l_shoulder: l_shoulder
  l_elbow: l_elbow
  l_wrist: l_wrist
  r_collar: r_collar
  r_shoulder: r_shoulder
  r_elbow: r_elbow
  r_wrist: r_wrist
ends:
  head: head:end
  l_wrist: l_wrist:end
  r_wrist: r_wrist:end
  l_toe: l_toe:end
  r_toe: r_toe:end
