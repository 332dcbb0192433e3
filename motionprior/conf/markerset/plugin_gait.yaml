# @package markerset
# Vicon Plug-in Gait full body (39 markers): 4 head, 5 torso (C7 T10 CLAV STRN RBAK), 7 per arm,
# pelvis LASI RASI LPSI RPSI, 6 per leg (THI KNE TIB ANK HEE TOE).
name: plugin_gait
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
  LASI: {joint: pelvis, offset: [0.11, -0.03, 0.1]}
  RASI: {joint: pelvis, offset: [-0.11, -0.03, 0.1]}
  LPSI: {joint: pelvis, offset: [0.06, -0.01, -0.09]}
  RPSI: {joint: pelvis, offset: [-0.06, -0.01, -0.09]}
  LTHI: {joint: l_hip, offset: [0.08, -0.22, 0.02]}
  RTHI: {joint: r_hip, offset: [-0.08, -0.22, 0.02]}
  LKNE: {joint: l_knee, offset: [0.05, 0, 0]}
  RKNE: {joint: r_knee, offset: [-0.05, 0, 0]}
  LTIB: {joint: l_knee, offset: [0.02, -0.2, 0.05]}
  RTIB: {joint: r_knee, offset: [-0.02, -0.2, 0.05]}
  LANK: {joint: l_ankle, offset: [0.045, 0, 0]}
  RANK: {joint: r_ankle, offset: [-0.045, 0, 0]}
  LHEE: {joint: l_ankle, offset: [0, -0.06, -0.05]}
  RHEE: {joint: r_ankle, offset: [0, -0.06, -0.05]}
  LTOE: {joint: l_ankle, offset: [0.005, -0.025, 0.1]}
  RTOE: {joint: r_ankle, offset: [-0.005, -0.025, 0.1]}
  C7: {joint: spine2, offset: [0, 0.11, -0.07]}
  T10: {joint: spine2, offset: [0, 0, -0.1]}
  CLAV: {joint: spine2, offset: [0, 0.1, 0.06]}
  STRN: {joint: spine2, offset: [0, 0, 0.1]}
  RBAK: {joint: spine2, offset: [-0.07, 0.05, -0.09]}
# rigid clusters (all labels on one joint): a position and orientation where >= 3 are seen
clusters:
  head: [LFHD, RFHD, LBHD, RBHD]
  thorax: [C7, T10, CLAV, STRN, RBAK]
  pelvis: [LASI, RASI, LPSI, RPSI]
  l_hand: [LWRA, LWRB, LFIN]
  r_hand: [RWRA, RWRB, RFIN]
  l_foot: [LANK, LHEE, LTOE]
  r_foot: [RANK, RHEE, RTOE]
# virtual markersets derived from the clusters: virtual marker -> cluster
virtual:
  sparse6: {head: head, pelvis: pelvis, l_wrist: l_hand, r_wrist: r_hand, l_ankle: l_foot, r_ankle: r_foot}
