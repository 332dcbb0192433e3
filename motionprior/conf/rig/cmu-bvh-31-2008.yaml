# CMU 31-joint BVH, cgspeed 2008 naming (LFingers/RFingers instead of LeftHandIndex1); frame 1 is a T-pose.
name: cmu-bvh-31-2008
units: cmu            # 1 unit = 1/0.45 inch
up: y
detect: [Hips, LHipJoint, LeftUpLeg, LowerBack, Spine1, LFingers]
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
  l_wrist: LFingers:end
  r_wrist: RFingers:end
  l_toe: LeftToeBase:end
  r_toe: RightToeBase:end
