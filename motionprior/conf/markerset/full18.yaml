# @package markerset
# The paper's initial markerset (Fig. 3a): 18 markers, each giving position and orientation.
# By body part; `joint` is a canonical joint, `offset` (metres, optional) is in that joint's frame.
name: full18
parts:
  torso:
    head: {joint: head}
    neck: {joint: neck}
    upper_chest: {joint: spine2}
    pelvis: {joint: pelvis}
  left_arm:
    l_shoulder: {joint: l_shoulder}
    l_elbow: {joint: l_elbow}
    l_wrist: {joint: l_wrist}
  right_arm:
    r_shoulder: {joint: r_shoulder}
    r_elbow: {joint: r_elbow}
    r_wrist: {joint: r_wrist}
  left_leg:
    l_hip: {joint: l_hip}
    l_knee: {joint: l_knee}
    l_ankle: {joint: l_ankle}
    l_toe: {joint: l_toe}
  right_leg:
    r_hip: {joint: r_hip}
    r_knee: {joint: r_knee}
    r_ankle: {joint: r_ankle}
    r_toe: {joint: r_toe}
