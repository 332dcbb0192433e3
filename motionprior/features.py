"""Pose vectors and windows: what the priors are fit on, and the exact way back to a motion.

A pose vector x_t (D,) holds the root's *tilt* (its rotation with the heading about +Y removed)
and the local rotation of every non-root joint of the canonical body, each as a rotation vector
(radians): D = 3 * (1 + 21) = 66. That layout (`PoseFeaturizer.canonical()`) is the one every
fit, evaluation and command uses; it depends on no data. (`PoseFeaturizer.fit`, a layout of the
joints that move in some motions, remains for experiments and reading older prior files.)
Heading and root position are kept beside the vector, not in it, so a walk is the same walk
anywhere in the room and facing any way.
A window stacks the current and m previous poses: X_t = [x_t, x_{t-1}, ..., x_{t-m}].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import roma
import torch

from motionprior.data import canonical
from motionprior.data.motion import Motion
from motionprior.data.skeleton import Skeleton
from motionprior.ops.so3 import heading_rotation, rotation_angle, split_heading


@dataclass
class PoseFeatures:
    """A motion as features: pose (T, D), heading (T,) radians, root positions (T, 3) metres."""

    pose: torch.Tensor
    heading: torch.Tensor
    root_positions: torch.Tensor


class PoseFeaturizer:
    """Encode local rotations as pose vectors and decode them back (differentiably).

    moving:  indices (> 0) of the joints in the vector, in order.
    fixed:   (J, 3, 3) rotation given to every joint not in the vector.
    """

    def __init__(self, num_joints: int, moving: Sequence[int], fixed: np.ndarray | None = None):
        moving = [int(j) for j in moving]
        if any(not 0 < j < num_joints for j in moving) or len(set(moving)) != len(moving):
            raise ValueError(f"moving joints must be distinct indices in 1..{num_joints - 1}")
        self.num_joints = num_joints
        self.moving = moving
        self.fixed = (
            np.broadcast_to(np.eye(3), (num_joints, 3, 3)).copy()
            if fixed is None
            else np.asarray(fixed)
        )

    @classmethod
    def fit(cls, motions: Sequence[Motion], tol_deg: float = 0.05) -> PoseFeaturizer:
        """Keep the joints whose rotation changes by more than `tol_deg` anywhere in `motions`.

        A data-dependent layout: no command uses it (they use `canonical()`, so that every
        command measures the same thing); for experiments on the layout itself."""
        if not motions:
            raise ValueError("PoseFeaturizer.fit needs at least one motion")
        J = motions[0].skeleton.num_joints
        first = motions[0].local_rotations[0]
        spread = np.zeros(J)
        for m in motions:
            if m.skeleton.num_joints != J:
                raise ValueError("all motions must share one skeleton layout (retarget them first)")
            dev = rotation_angle(np.swapaxes(first, -1, -2)[None] @ m.local_rotations)  # (T, J)
            spread = np.maximum(spread, dev.max(axis=0))
        moving = [j for j in range(1, J) if np.degrees(spread[j]) > tol_deg]
        return cls(J, moving, first.copy())

    @classmethod
    def canonical(cls) -> PoseFeaturizer:
        """The one pose layout: the root tilt and the 21 non-root canonical joints."""
        return cls.full(len(canonical.JOINTS))

    @property
    def is_canonical(self) -> bool:
        """Whether this is the one layout (`canonical()`): every canonical joint in the vector."""
        return self.num_joints == len(canonical.JOINTS) and self.moving == list(
            range(1, self.num_joints)
        )

    @classmethod
    def full(cls, num_joints: int) -> PoseFeaturizer:
        """Every non-root joint in the vector: a layout fitted on no data, the same in every
        job (an evaluation's layout then cannot depend on its test clips)."""
        return cls(num_joints, range(1, num_joints))

    @property
    def dim(self) -> int:
        return 3 * (1 + len(self.moving))

    def joint_names(self, skeleton: Skeleton) -> list[str]:
        """Names of the 3-blocks of a pose vector (the first is the root tilt)."""
        return [f"{skeleton.joint_names[0]}_tilt"] + [skeleton.joint_names[j] for j in self.moving]

    def encode(self, local_rotations: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(..., J, 3, 3) local rotations -> pose (..., D), heading (...,)."""
        heading, tilt = split_heading(local_rotations[..., 0, :, :])
        rots = torch.cat([tilt.unsqueeze(-3), local_rotations[..., self.moving, :, :]], dim=-3)
        return roma.rotmat_to_rotvec(rots).flatten(-2), heading

    def decode(self, pose: torch.Tensor, heading: torch.Tensor | None = None) -> torch.Tensor:
        """pose (..., D) [and heading (...,)] -> local rotations (..., J, 3, 3), differentiable."""
        if pose.shape[-1] != self.dim:
            raise ValueError(f"pose vectors must have {self.dim} values, got {pose.shape[-1]}")
        rots = roma.rotvec_to_rotmat(pose.unflatten(-1, (-1, 3)))  # (..., 1 + n_moving, 3, 3)
        root = rots[..., 0, :, :]
        if heading is not None:
            root = heading_rotation(heading.to(pose.dtype)) @ root
        fixed = torch.as_tensor(self.fixed, dtype=pose.dtype, device=pose.device)
        out = fixed.expand(*pose.shape[:-1], self.num_joints, 3, 3)
        index = torch.as_tensor([0, *self.moving], device=pose.device)
        blocks = torch.cat([root.unsqueeze(-3), rots[..., 1:, :, :]], dim=-3)
        return out.index_copy(-3, index, blocks)

    def from_motion(self, motion: Motion) -> PoseFeatures:
        if motion.skeleton.num_joints != self.num_joints:
            raise ValueError(
                f"featurizer is for {self.num_joints} joints, "
                f"motion has {motion.skeleton.num_joints}"
            )
        pose, heading = self.encode(torch.as_tensor(motion.local_rotations))
        return PoseFeatures(pose, heading, torch.as_tensor(motion.root_positions))

    def to_motion(
        self, feats: PoseFeatures, skeleton: Skeleton, fps: float, name: str = ""
    ) -> Motion:
        rots = self.decode(feats.pose, feats.heading)
        return Motion(
            name, fps, skeleton, feats.root_positions.detach().numpy(), rots.detach().numpy()
        )

    def state_dict(self) -> dict:
        return {
            "num_joints": self.num_joints,
            "moving": list(self.moving),
            "fixed": self.fixed.tolist(),
        }

    @classmethod
    def from_state_dict(cls, state: dict) -> PoseFeaturizer:
        return cls(state["num_joints"], state["moving"], np.asarray(state["fixed"]))


def windows(pose: torch.Tensor, m: int) -> torch.Tensor:
    """(T, D) poses -> (T - m, (m + 1) D) windows [x_t, x_{t-1}, ..., x_{t-m}] for t = m..T-1."""
    T = pose.shape[0]
    if T <= m:
        return pose.new_zeros((0, (m + 1) * pose.shape[1]))
    return torch.cat([pose[m - k : T - k] for k in range(m + 1)], dim=1)


def mirror_poses(pose: torch.Tensor, featurizer: PoseFeaturizer) -> torch.Tensor:
    """(..., D) canonical pose vectors -> the same poses mirrored left-right (x -> -x).

    In the canonical frame (+X the character's left) the mirror M = diag(-1, 1, 1) maps a
    local rotation R to M R M, whose rotation vector is (w_x, -w_y, -w_z); the left and right
    joints swap blocks. A right punch becomes a left punch: the standard augmentation.
    """
    if featurizer.num_joints != len(canonical.JOINTS):
        raise ValueError("mirroring needs the canonical body's joints")
    twin = [canonical.INDEX[canonical.LEFT_RIGHT.get(n, n)] for n in canonical.JOINTS]
    blocks = [0, *featurizer.moving]  # joint of each 3-block (0: the root's tilt)
    where = {j: b for b, j in enumerate(blocks)}
    missing = [canonical.JOINTS[twin[j]] for j in blocks if twin[j] not in where]
    if missing:
        raise ValueError(f"cannot mirror a pose layout without joints {missing}")
    x = pose.unflatten(-1, (len(blocks), 3))[..., [where[twin[j]] for j in blocks], :]
    sign = torch.tensor([1.0, -1.0, -1.0], dtype=pose.dtype, device=pose.device)
    return (x * sign).flatten(-2)
