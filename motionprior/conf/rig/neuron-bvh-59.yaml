# Perception Neuron / Axis Neuron 59-joint skeleton, cm, bind pose is a T-pose. No toe joint.
name: neuron-bvh-59
units: cm
up: y
detect: [Hips, Spine3, LeftHandThumb1, LeftInHandIndex]
joints:
  pelvis: Hips
  l_hip: LeftUpLeg
  l_knee: LeftLeg
  l_ankle: LeftFoot
  l_toe: {at: "LeftFoot:end"}          # static toe at the foot's end site
  r_hip: RightUpLeg
  r_knee: RightLeg
  r_ankle: RightFoot
  r_toe: {at: "RightFoot:end"}
  spine: Spine
  spine1: Spine2
  spine2: Spine3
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
  r_wrist: RightHandMiddle3:end
  l_wrist: LeftHandMiddle3:end
  r_toe: {extend: 0.35}
  l_toe: {extend: 0.35}
