"""Public contract (DESIGN.md): `motionprior.kinematics.ForwardKinematics`.

Forward kinematics lives in `motionprior.ops.kinematics`; this module re-exports it.
"""

from motionprior.ops.kinematics import ForwardKinematics

__all__ = ["ForwardKinematics"]
