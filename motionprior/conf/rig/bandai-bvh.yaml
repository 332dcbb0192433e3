# Bandai Namco Research Motion dataset rig (root joint_Root, 6 channels on every joint), cm, 30 fps.
# Its bind pose lays every bone along +X; the retarget never uses it (geometry of the motion only).
name: bandai-bvh
units: cm
up: y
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
ends:                   # as the automatic map finds them (motionprior-data rig FILE)
  head: Head:end
  r_wrist: Hand_R:end
  l_wrist: Hand_L:end
  l_toe: Toes_L:end
  r_toe: Toes_R:end
