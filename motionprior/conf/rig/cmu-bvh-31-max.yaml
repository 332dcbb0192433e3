# CMU 31-joint BVH, cgspeed 3ds Max-friendly naming; its bind pose has the arms down.
name: cmu-bvh-31-max
units: cmu
up: y
rest: bind            # arms are swung up to the T-pose by rest-pose normalisation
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
ends:
  head: Head:end
  l_wrist: LFingers:end
  r_wrist: RFingers:end
  l_toe: LeftToe:end
  r_toe: RightToe:end
# limb twist so elbows flex about -/+Y and knees about +X (from the data:
#   motionprior-data calibrate-rig cmu-asf,cmu-bvh-31,cmu-bvh-31-2008,cmu-bvh-31-max)
twist: {l_shoulder: 29.32, r_shoulder: -29.41, l_hip: 0.05, r_hip: -0.08}
