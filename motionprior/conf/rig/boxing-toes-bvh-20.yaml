# 20-joint legacy sample skeleton (assimp's Boxing_Toes.bvh), cm; bind pose is a T-pose.
name: boxing-toes-bvh-20
units: cm
up: y
detect: [Hips, Ab, Chest, LeftCollar, LeftToes]
joints:
  pelvis: Hips
  l_hip: LeftHip
  l_knee: LeftKnee
  l_ankle: LeftAnkle
  l_toe: LeftToes
  r_hip: RightHip
  r_knee: RightKnee
  r_ankle: RightAnkle
  r_toe: RightToes
  spine: Ab
  spine1: {between: [spine, spine2]}   # no native joint: takes half of the spine-chest bend
  spine2: Chest
  neck: Neck
  head: Head
  l_collar: LeftCollar
  l_shoulder: LeftShoulder
  l_elbow: LeftElbow
  l_wrist: LeftWrist
  r_collar: RightCollar
  r_shoulder: RightShoulder
  r_elbow: RightElbow
  r_wrist: RightWrist
ends:                   # as the automatic map finds them (motionprior-data rig FILE)
  head: Head:end
  l_wrist: LeftWrist:end
  r_wrist: RightWrist:end
  l_toe: LeftToes:end
  r_toe: RightToes:end
