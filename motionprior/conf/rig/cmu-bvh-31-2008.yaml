# CMU 31-joint BVH, cgspeed 2008 naming (LFingers/RFingers instead of LeftHandIndex1); frame 1 is a T-pose.
name: cmu-bvh-31-2008
units: cmu            # 1 unit = 1/0.45 inch
up: y
rest: bind            # the bind pose (all rotations zero) is CMU's T-pose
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
ends:
  head: Head:end
  l_wrist: LFingers:end
  r_wrist: RFingers:end
  l_toe: LeftToeBase:end
  r_toe: RightToeBase:end
# limb twist so elbows flex about -/+Y and knees about +X (from the data:
#   motionprior-data calibrate-rig cmu-asf,cmu-bvh-31,cmu-bvh-31-2008,cmu-bvh-31-max)
twist: {l_shoulder: 29.32, r_shoulder: -29.41, l_hip: 0.05, r_hip: -0.08}
