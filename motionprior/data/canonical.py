"""The canonical body: 22 joints every rig is retargeted onto, and its T-pose.

In the canonical T-pose every joint frame is aligned with the world (Y up, +Z forward,
+X the character's left): spine and head straight up, arms straight out to the sides, legs
straight down, feet forward. A canonical local rotation of identity therefore means "this
segment is as in the T-pose", whatever rig the motion came from.
"""

from __future__ import annotations

import numpy as np

# (name, parent, T-pose direction of the bone to its primary child / end site)
_DOWN, _UP = (0.0, -1.0, 0.0), (0.0, 1.0, 0.0)
_LEFT, _RIGHT = (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0)
_FOOT = (0.0, -0.25, 0.968246)  # ankle to toe points forward and ~14.5 deg down
_FWD = (0.0, 0.0, 1.0)

CANONICAL: list[tuple[str, str | None, tuple[float, float, float]]] = [
    ("pelvis", None, _UP),
    ("l_hip", "pelvis", _DOWN),
    ("l_knee", "l_hip", _DOWN),
    ("l_ankle", "l_knee", _FOOT),
    ("l_toe", "l_ankle", _FWD),
    ("r_hip", "pelvis", _DOWN),
    ("r_knee", "r_hip", _DOWN),
    ("r_ankle", "r_knee", _FOOT),
    ("r_toe", "r_ankle", _FWD),
    ("spine", "pelvis", _UP),
    ("spine1", "spine", _UP),
    ("spine2", "spine1", _UP),
    ("neck", "spine2", _UP),
    ("head", "neck", _UP),
    ("l_collar", "spine2", _LEFT),
    ("l_shoulder", "l_collar", _LEFT),
    ("l_elbow", "l_shoulder", _LEFT),
    ("l_wrist", "l_elbow", _LEFT),
    ("r_collar", "spine2", _RIGHT),
    ("r_shoulder", "r_collar", _RIGHT),
    ("r_elbow", "r_shoulder", _RIGHT),
    ("r_wrist", "r_elbow", _RIGHT),
]
JOINTS: list[str] = [n for n, _, _ in CANONICAL]
INDEX: dict[str, int] = {n: i for i, n in enumerate(JOINTS)}
PARENTS: list[int] = [-1 if p is None else INDEX[p] for _, p, _ in CANONICAL]
T_DIRECTIONS: np.ndarray = np.array([d for _, _, d in CANONICAL]) / np.linalg.norm(
    np.array([d for _, _, d in CANONICAL]), axis=1, keepdims=True
)
# The child whose position the bone of each joint points at (None: the joint's end site).
PRIMARY_CHILD: dict[str, str | None] = {
    "pelvis": "spine",
    "spine": "spine1",
    "spine1": "spine2",
    "spine2": "neck",
    "neck": "head",
    "head": None,
    "l_collar": "l_shoulder",
    "l_shoulder": "l_elbow",
    "l_elbow": "l_wrist",
    "l_wrist": None,
    "r_collar": "r_shoulder",
    "r_shoulder": "r_elbow",
    "r_elbow": "r_wrist",
    "r_wrist": None,
    "l_hip": "l_knee",
    "l_knee": "l_ankle",
    "l_ankle": "l_toe",
    "l_toe": None,
    "r_hip": "r_knee",
    "r_knee": "r_ankle",
    "r_ankle": "r_toe",
    "r_toe": None,
}
# Joints aligned by heading only (feet keep the rig's flat-foot pitch).
YAW_ONLY = ("l_ankle", "r_ankle", "l_toe", "r_toe")
# Limb chains whose twist is set anatomically: the hinge below must flex about this axis.
HINGES: dict[str, tuple[str, tuple[float, float, float]]] = {
    "l_shoulder": ("l_elbow", (0.0, -1.0, 0.0)),  # forearm swings forward (+Z)
    "r_shoulder": ("r_elbow", (0.0, 1.0, 0.0)),
    "l_hip": ("l_knee", (1.0, 0.0, 0.0)),  # shin swings backward
    "r_hip": ("r_knee", (1.0, 0.0, 0.0)),
}
END_JOINTS = ("head", "l_wrist", "r_wrist", "l_toe", "r_toe")
# Joints whose T-pose frame is fixed by two directions (up and left), not by one bone.
SECONDARY: dict[str, tuple[str, str]] = {
    "pelvis": ("l_hip", "r_hip"),
    "spine2": ("l_shoulder", "r_shoulder"),
}
LEFT_RIGHT: dict[str, str] = {
    n: (n.replace("l_", "r_", 1) if n.startswith("l_") else n.replace("r_", "l_", 1))
    for n in JOINTS
    if n[:2] in ("l_", "r_")
}
