# 20-joint legacy sample skeleton (assimp's Boxing_Toes.bvh), cm; bind pose is a T-pose.
name: boxing-toes-bvh-20
units: cm
up: y
rest: bind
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
ends:
  head: Head:end
  l_wrist: LeftWrist:end
  r_wrist: RightWrist:end
  l_toe: LeftToes:end
  r_toe: RightToes:end
# limb twist so elbows flex about -/+Y and knees about +X (from the data:
#   motionprior-data calibrate-rig boxing-toes-bvh-20)
twist: {l_shoulder: 22.3, r_shoulder: -24.87, l_hip: 3.55, r_hip: -9.39}
