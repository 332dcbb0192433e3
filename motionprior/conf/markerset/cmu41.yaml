# @package markerset
# The CMU Graphics Lab / Vicon 41-marker set (mocap.cs.cmu.edu marker placement guide): 4 head,
# 5 torso (C7 T10 CLAV STRN RBAC), 7 per arm, 4 waist, 7 per leg.
name: cmu41
physical: true
# label: {joint: canonical joint it is rigidly attached to, offset: metres in that joint's frame
# (canonical T-pose axes: +X the body's left, +Y up, +Z forward)} -- an initial guess that
# calibration refines per subject
markers:
  LFHD: {joint: head, offset: [0.055, 0.08, 0.08]}
  RFHD: {joint: head, offset: [-0.055, 0.08, 0.08]}
  LBHD: {joint: head, offset: [0.055, 0.06, -0.08]}
  RBHD: {joint: head, offset: [-0.055, 0.06, -0.08]}
  LSHO: {joint: l_collar, offset: [0.2, 0.1, -0.01]}
  RSHO: {joint: r_collar, offset: [-0.2, 0.1, -0.01]}
  LUPA: {joint: l_shoulder, offset: [0.14, 0.03, -0.045]}
  RUPA: {joint: r_shoulder, offset: [-0.14, 0.03, -0.045]}
  LELB: {joint: l_shoulder, offset: [0.275, 0.02, -0.04]}
  RELB: {joint: r_shoulder, offset: [-0.275, 0.02, -0.04]}
  LFRM: {joint: l_elbow, offset: [0.1, 0.03, -0.04]}
  RFRM: {joint: r_elbow, offset: [-0.1, 0.03, -0.04]}
  LWRA: {joint: l_wrist, offset: [0, 0.02, 0.03]}
  RWRA: {joint: r_wrist, offset: [0, 0.02, 0.03]}
  LWRB: {joint: l_wrist, offset: [0, 0.02, -0.03]}
  RWRB: {joint: r_wrist, offset: [0, 0.02, -0.03]}
  LFIN: {joint: l_wrist, offset: [0.08, 0.025, 0]}
  RFIN: {joint: r_wrist, offset: [-0.08, 0.025, 0]}
  LFWT: {joint: pelvis, offset: [0.11, -0.03, 0.1]}
  RFWT: {joint: pelvis, offset: [-0.11, -0.03, 0.1]}
  LBWT: {joint: pelvis, offset: [0.06, -0.01, -0.09]}
  RBWT: {joint: pelvis, offset: [-0.06, -0.01, -0.09]}
  LTHI: {joint: l_hip, offset: [0.08, -0.22, 0.02]}
  RTHI: {joint: r_hip, offset: [-0.08, -0.22, 0.02]}
  LKNE: {joint: l_knee, offset: [0.05, 0, 0]}
  RKNE: {joint: r_knee, offset: [-0.05, 0, 0]}
  LSHN: {joint: l_knee, offset: [0.02, -0.2, 0.05]}
  RSHN: {joint: r_knee, offset: [-0.02, -0.2, 0.05]}
  LANK: {joint: l_ankle, offset: [0.045, 0, 0]}
  RANK: {joint: r_ankle, offset: [-0.045, 0, 0]}
  LHEE: {joint: l_ankle, offset: [0, -0.06, -0.05]}
  RHEE: {joint: r_ankle, offset: [0, -0.06, -0.05]}
  LTOE: {joint: l_ankle, offset: [0.005, -0.025, 0.1]}
  RTOE: {joint: r_ankle, offset: [-0.005, -0.025, 0.1]}
  LMT5: {joint: l_ankle, offset: [0.045, -0.04, 0.07]}
  RMT5: {joint: r_ankle, offset: [-0.045, -0.04, 0.07]}
  C7: {joint: spine2, offset: [0, 0.11, -0.07]}
  T10: {joint: spine2, offset: [0, 0, -0.1]}
  CLAV: {joint: spine2, offset: [0, 0.1, 0.06]}
  STRN: {joint: spine2, offset: [0, 0, 0.1]}
  RBAC: {joint: spine2, offset: [-0.07, 0.05, -0.09]}
# rigid clusters (all labels on one joint): a position and orientation where >= 3 are seen
clusters:
  head: [LFHD, RFHD, LBHD, RBHD]
  thorax: [C7, T10, CLAV, STRN, RBAC]
  pelvis: [LFWT, RFWT, LBWT, RBWT]
  l_hand: [LWRA, LWRB, LFIN]
  r_hand: [RWRA, RWRB, RFIN]
  l_foot: [LANK, LHEE, LTOE, LMT5]
  r_foot: [RANK, RHEE, RTOE, RMT5]
# virtual markersets derived from the clusters: virtual marker -> cluster
virtual:
  sparse6: {head: head, pelvis: pelvis, l_wrist: l_hand, r_wrist: r_hand, l_ankle: l_foot, r_ankle: r_foot}
