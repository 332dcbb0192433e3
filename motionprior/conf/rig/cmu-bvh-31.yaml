# CMU 31-joint BVH, cgspeed 2010 MotionBuilder-friendly naming (also TMoCo, Xia/Aberman).
name: cmu-bvh-31
units: cmu            # 1 unit = 1/0.45 inch
up: y
detect: [Hips, LHipJoint, LeftUpLeg, LowerBack, Spine1, LeftHandIndex1]
joints:
  pelvis: Hips
  l_hip: LeftUpLeg
  l_knee: LeftLeg
  l_ankle: LeftFoot
  l_toe: LeftToeBase
  r_hip: RightUpLeg
  r_knee: RightLeg
  r_ankle: RightFoot
  r_toe: RightToeBase
  spine: LowerBack
  spine1: Spine
  spine2: Spine1
  neck: Neck
  head: Head
  l_collar: LeftShoulder
  l_shoulder: LeftArm
  l_elbow: LeftForeArm
  l_wrist: LeftHand
  r_collar: RightShoulder
  r_shoulder: RightArm
  r_elbow: RightForeArm
  r_wrist: RightHand
ends:                   # as the automatic map finds them (motionprior-data rig FILE)
  head: Head:end
  r_wrist: RightHandIndex1:end
  l_wrist: LeftHandIndex1:end
  l_toe: LeftToeBase:end
  r_toe: RightToeBase:end
