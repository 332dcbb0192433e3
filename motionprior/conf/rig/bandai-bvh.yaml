# Bandai Namco Research Motion dataset rig (root joint_Root, 6 channels on every joint), cm, 30 fps.
# Its bind pose lays every bone along +X, so the rest pose is a standing frame of its own data,
# swung onto the canonical T-pose (arms out) by rest-pose normalisation.
name: bandai-bvh
units: cm
up: y
rest: pose
detect: [joint_Root, Hips, Chest, UpperArm_L, LowerLeg_L, Toes_L]
joints:
  pelvis: Hips
  l_hip: UpperLeg_L
  l_knee: LowerLeg_L
  l_ankle: Foot_L
  l_toe: Toes_L
  r_hip: UpperLeg_R
  r_knee: LowerLeg_R
  r_ankle: Foot_R
  r_toe: Toes_R
  spine: Spine
  spine1:                 # no native joint: takes half of the spine-chest bend
    between: [spine, spine2]
  spine2: Chest
  neck: Neck
  head: Head
  l_collar: Shoulder_L
  l_shoulder: UpperArm_L
  l_elbow: LowerArm_L
  l_wrist: Hand_L
  r_collar: Shoulder_R
  r_shoulder: UpperArm_R
  r_elbow: LowerArm_R
  r_wrist: Hand_R
ends:
  head: {extend: 0.9}
  l_wrist: {extend: 0.35}
  r_wrist: {extend: 0.35}
  l_toe: {extend: 0.4}
  r_toe: {extend: 0.4}
# limb twist so elbows flex about -/+Y and knees about +X (from the data:
#   motionprior-data calibrate-rig bandai-bvh)
twist: {l_shoulder: -7.8, r_shoulder: 9.84, l_hip: -2.07, r_hip: -19.89}
# frame 0 of BandaiNamcoResearchInc__Bandai-Namco-Research-Motiondataset/Bandai-Namco-Research-Motiondataset-2/data/dataset-2_walk_normal_001.bvh
# (regenerate: motionprior-data rest-pose <that file> --frame 0)
rest_pose:
  Hips: [-0.097192, -0.080677, 1.573265]
  Spine: [1.591592, -0.066094, 0.057218]
  Chest: [0.043339, -0.011251, 0.021017]
  Neck: [-0.008265, 0.039406, 0.039217]
  Head: [0.000809, -0.066692, 0.10416]
  Shoulder_L: [-0.944271, -0.922085, -1.340133]
  UpperArm_L: [0.414253, -0.463615, -1.245689]
  LowerArm_L: [0.140944, -0.480377, 0.034583]
  Hand_L: [0.103657, -0.149145, 0.083606]
  Shoulder_R: [1.038077, -0.905528, 1.221517]
  UpperArm_R: [0.526413, -0.577413, -1.080244]
  LowerArm_R: [0.097499, -0.485213, 0.024133]
  Hand_R: [0.10206, -0.10245, 0.113225]
  UpperLeg_L: [0.301659, -0.124649, 3.118166]
  LowerLeg_L: [0.001303, 0.26755, -0.000175]
  Foot_L: [-0.006225, -0.965861, 0.030245]
  Toes_L: [-0.00056, -0.312026, 4.8e-05]
  UpperLeg_R: [2.909689, -0.018018, -0.00846]
  LowerLeg_R: [0.000409, 0.248231, 6.0e-06]
  Foot_R: [-0.015187, -1.102827, 0.087244]
  Toes_R: [-0.001853, -0.364274, 0.000158]
