# @package markerset
# The paper's reduced markerset (Fig. 3b): head, pelvis, both wrists, both ankles; the six
# trackers of Chai & Hodgins 2005 and Liu et al. 2011. Each gives position and orientation.
name: sparse6
parts:
  torso:
    head: {joint: head}
    pelvis: {joint: pelvis}
  left_arm:
    l_wrist: {joint: l_wrist}
  right_arm:
    r_wrist: {joint: r_wrist}
  left_leg:
    l_ankle: {joint: l_ankle}
  right_leg:
    r_ankle: {joint: r_ankle}
