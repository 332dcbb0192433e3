# CMU Acclaim ASF/AMC (31 bones with the root). Joints sit at the start of their bone.
name: cmu-asf
units: asf            # the ASF's own `length` unit (CMU: 1/0.45 inch)
up: y
detect: [root, lhipjoint, lfemur, ltibia, lowerback, thorax, lclavicle, lhumerus]
joints:
  pelvis: root
  l_hip: lfemur
  l_knee: ltibia
  l_ankle: lfoot
  l_toe: ltoes
  r_hip: rfemur
  r_knee: rtibia
  r_ankle: rfoot
  r_toe: rtoes
  spine: lowerback
  spine1: upperback
  spine2: thorax
  neck: lowerneck
  head: head
  l_collar: lclavicle
  l_shoulder: lhumerus
  l_elbow: lradius
  l_wrist: lwrist
  r_collar: rclavicle
  r_shoulder: rhumerus
  r_elbow: rradius
  r_wrist: rwrist
ends:                   # as the automatic map finds them (motionprior-data rig FILE)
  head: head:end
  r_wrist: rfingers:end
  l_wrist: lfingers:end
  l_toe: ltoes:end
  r_toe: rtoes:end
