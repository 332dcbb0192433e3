# Reallusion iClone / Character Creator rig (root RL_BoneRoot, ~100 joints incl. twist bones and face), cm, 60 fps.
# Its bind pose is not a posture (Z-up root frame); the rest pose is the T-pose frame of 007_05.
name: iclone-cc-bvh
units: cm
up: y
rest: pose
detect: [CC_Base_Hip, CC_Base_Waist, CC_Base_L_Upperarm]
joints: {pelvis: CC_Base_Hip, l_hip: CC_Base_L_Thigh, l_knee: CC_Base_L_Calf, l_ankle: CC_Base_L_Foot, l_toe: CC_Base_L_ToeBase,
  r_hip: CC_Base_R_Thigh, r_knee: CC_Base_R_Calf, r_ankle: CC_Base_R_Foot, r_toe: CC_Base_R_ToeBase, spine: CC_Base_Waist,
  spine1: CC_Base_Spine01, spine2: CC_Base_Spine02, neck: CC_Base_NeckTwist01, head: CC_Base_Head, l_collar: CC_Base_L_Clavicle,
  l_shoulder: CC_Base_L_Upperarm, l_elbow: CC_Base_L_Forearm, l_wrist: CC_Base_L_Hand, r_collar: CC_Base_R_Clavicle, r_shoulder: CC_Base_R_Upperarm,
  r_elbow: CC_Base_R_Forearm, r_wrist: CC_Base_R_Hand}
ends:
  head: {extend: 0.9}
  l_wrist: CC_Base_L_Mid1
  r_wrist: CC_Base_R_Mid1
  l_toe: {extend: 0.4}
  r_toe: {extend: 0.4}
# limb twist so elbows flex about -/+Y and knees about +X (from the data:
#   motionprior-data calibrate-rig iclone-cc-bvh)
twist: {l_shoulder: 31.28, r_shoulder: -31.03, l_hip: 0.1, r_hip: -0.09}
# frame 0 of DragonForgedTheArtist__IClone-CMU-Mocap/All_BVH/subjects/007/007_05.bvh
# (regenerate: motionprior-data rest-pose <that file> --frame 0)
rest_pose:
  CC_Base_Hip: [-3.0e-06, 8.0e-06, -0.003368]
  CC_Base_Pelvis: [0.205431, -0.0, 1.0e-06]
  CC_Base_L_Thigh: [-0.001353, 0.453354, 3.107178]
  CC_Base_L_Calf: [-0.165107, -0.00168, -0.001246]
  CC_Base_L_Foot: [1.425128, -0.096185, 0.067086]
  CC_Base_L_ToeBase: [0.324785, 0.049733, -0.040013]
  CC_Base_R_Thigh: [0.00268, -0.437201, -3.101906]
  CC_Base_R_Calf: [-0.146134, 0.001406, 0.000594]
  CC_Base_R_Foot: [1.416118, 0.096108, -0.067315]
  CC_Base_R_ToeBase: [0.32486, -0.04973, 0.039814]
  CC_Base_Waist: [0.283356, 0.000476, 0.003347]
  CC_Base_Spine01: [-0.370879, 2.0e-06, -1.0e-06]
  CC_Base_Spine02: [-0.092706, -3.5e-05, 2.3e-05]
  CC_Base_NeckTwist01: [0.376227, -5.1e-05, -1.9e-05]
  CC_Base_NeckTwist02: [-0.027795, -1.7e-05, -1.3e-05]
  CC_Base_Head: [-0.168411, 7.3e-05, 9.0e-06]
  CC_Base_L_Clavicle: [-0.056864, 0.345304, -1.504855]
  CC_Base_L_Upperarm: [0.270331, 0.000167, -0.071125]
  CC_Base_L_Forearm: [0.002703, 0.000157, 0.021893]
  CC_Base_L_Hand: [-0.053329, -0.002817, -0.078503]
  CC_Base_L_Mid1: [0.060801, -0.001616, 0.027575]
  CC_Base_R_Clavicle: [-0.056755, -0.345222, 1.504874]
  CC_Base_R_Upperarm: [0.27283, -0.004129, 0.070594]
  CC_Base_R_Forearm: [0.002427, -0.00014, -0.021955]
  CC_Base_R_Hand: [-0.056115, 0.002846, 0.078797]
  CC_Base_R_Mid1: [0.06362, 0.001497, -0.028087]
