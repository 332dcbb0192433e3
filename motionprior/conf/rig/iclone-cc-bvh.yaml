# Reallusion iClone / Character Creator rig (root RL_BoneRoot, ~100 joints incl. twist bones and face), cm, 60 fps.
# Its bind pose is not a posture (Z-up root frame); the retarget never uses it.
name: iclone-cc-bvh
units: cm
up: y
detect: [CC_Base_Hip, CC_Base_Waist, CC_Base_L_Upperarm]
joints: {pelvis: CC_Base_Hip, l_hip: CC_Base_L_Thigh, l_knee: CC_Base_L_Calf, l_ankle: CC_Base_L_Foot, l_toe: CC_Base_L_ToeBase,
  r_hip: CC_Base_R_Thigh, r_knee: CC_Base_R_Calf, r_ankle: CC_Base_R_Foot, r_toe: CC_Base_R_ToeBase, spine: CC_Base_Waist,
  spine1: CC_Base_Spine01, spine2: CC_Base_Spine02, neck: CC_Base_NeckTwist01, head: CC_Base_Head, l_collar: CC_Base_L_Clavicle,
  l_shoulder: CC_Base_L_Upperarm, l_elbow: CC_Base_L_Forearm, l_wrist: CC_Base_L_Hand, r_collar: CC_Base_R_Clavicle, r_shoulder: CC_Base_R_Upperarm,
  r_elbow: CC_Base_R_Forearm, r_wrist: CC_Base_R_Hand}
ends:                   # as the automatic map finds them (motionprior-data rig FILE)
  head: {extend: 0.9}
  r_wrist: CC_Base_R_Mid3
  l_wrist: CC_Base_L_Mid3
  l_toe: CC_Base_L_BigToe1
  r_toe: CC_Base_R_BigToe1
