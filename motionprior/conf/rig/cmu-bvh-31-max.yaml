# CMU 31-joint BVH, cgspeed 3ds Max-friendly naming (its bind pose has the arms down: not used).
name: cmu-bvh-31-max
units: cmu
up: y
detect: [Hips, LHipJoint, LeftHip, lowerback, Chest2, lowerneck, LeftCollar]
joints:
  pelvis: Hips
  l_hip: LeftHip
  l_knee: LeftKnee
  l_ankle: LeftAnkle
  l_toe: LeftToe
  r_hip: RightHip
  r_knee: RightKnee
  r_ankle: RightAnkle
  r_toe: RightToe
  spine: lowerback
  spine1: Chest
  spine2: Chest2
  neck: lowerneck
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
  r_wrist: RFingers:end
  l_wrist: LFingers:end
  l_toe: LeftToe:end
  r_toe: RightToe:end
