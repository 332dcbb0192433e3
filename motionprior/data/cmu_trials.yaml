# Named CMU trial lists for `motionprior-data download cmu --list NAME`.
#
# Each list maps a motion category to CMU Graphics Lab trial ids (subject_trial, as in the
# database index at http://mocap.cs.cmu.edu). The ids MUST stay quoted: unquoted, YAML 1.1 reads
# 13_32 as the integer 1332 and 02_01 as an octal number.

# The four motion categories of the paper: walking, jumping, punching/boxing, golf swing.
paper:
  # 02_01-02, 07_01-12, 08_01-11 (incl. slow/brisk walk, stride), 35_01-16, 35_28-34: walk
  # (35_17-26 are run/jog and 35_27 navigates around obstacles, so they are left out)
  walking: [
    "02_01", "02_02", "07_01", "07_02", "07_03", "07_04", "07_05", "07_06", "07_07",
    "07_08", "07_09", "07_10", "07_11", "07_12", "08_01", "08_02", "08_03", "08_04",
    "08_05", "08_06", "08_07", "08_08", "08_09", "08_10", "08_11", "35_01", "35_02",
    "35_03", "35_04", "35_05", "35_06", "35_07", "35_08", "35_09", "35_10", "35_11",
    "35_12", "35_13", "35_14", "35_15", "35_16", "35_28", "35_29", "35_30", "35_31",
    "35_32", "35_33", "35_34"
  ]
  # 13_11/13/19/32: forward jump; 13_39-42: jump; 16_01-02: jump, 16_03-04: high jump,
  # 16_05-07/09-10: forward jump (16_08 is a run); 118_01-30: jump (118_31-32 are calibration poses)
  jumping: [
    "13_11", "13_13", "13_19", "13_32", "13_39", "13_40", "13_41", "13_42", "16_01",
    "16_02", "16_03", "16_04", "16_05", "16_06", "16_07", "16_09", "16_10", "118_01",
    "118_02", "118_03", "118_04", "118_05", "118_06", "118_07", "118_08", "118_09",
    "118_10", "118_11", "118_12", "118_13", "118_14", "118_15", "118_16", "118_17",
    "118_18", "118_19", "118_20", "118_21", "118_22", "118_23", "118_24", "118_25",
    "118_26", "118_27", "118_28", "118_29", "118_30"
  ]
  # 02_05: punch/strike; 13_17-18, 14_01-03, 15_13, 17_10: boxing; 143_23: punching;
  # 144_13-14: left punch sequence, 144_20-21: punch sequence
  punching: [
    "02_05", "13_17", "13_18", "14_01", "14_02", "14_03", "15_13", "17_10", "143_23",
    "144_13", "144_14", "144_20", "144_21"
  ]
  # 64_01-10: swing (64_11-15 are putts, 64_16-30 placing tee/ball, picking up ball)
  golf: [
    "64_01", "64_02", "64_03", "64_04", "64_05", "64_06", "64_07", "64_08", "64_09",
    "64_10"
  ]

# One short trial per category: a quick smoke test of the whole pipeline.
small:
  walking: ["02_01"]
  jumping: ["16_01"]
  punching: ["14_01"]
  golf: ["64_01"]
