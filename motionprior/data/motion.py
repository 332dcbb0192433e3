"""A motion clip: a skeleton plus per-frame root positions and local joint rotations."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from motionprior.data.skeleton import Skeleton


@dataclass
class Motion:
    """One clip, in metres and rotation matrices.

    root_positions:     (T, 3) position of the root joint in the world, metres.
    local_rotations:    (T, J, 3, 3) rotation of each joint relative to its parent's frame.
    local_translations: optional (T, J, 3): per-frame offsets of joints whose translation
                        channels move (Bandai's Hips under a static joint_Root); None when every
                        non-root joint sits at its rest offset.
    """

    name: str
    fps: float
    skeleton: Skeleton
    root_positions: np.ndarray
    local_rotations: np.ndarray
    local_translations: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.root_positions = np.asarray(self.root_positions, dtype=np.float64)
        self.local_rotations = np.asarray(self.local_rotations, dtype=np.float64)
        t, j = self.local_rotations.shape[:2]
        if self.local_rotations.shape != (t, j, 3, 3):
            raise ValueError(
                f"local_rotations must be (T, J, 3, 3), got {self.local_rotations.shape}"
            )
        if j != self.skeleton.num_joints:
            raise ValueError(
                f"{j} joints of rotations for a {self.skeleton.num_joints}-joint skeleton"
            )
        if self.root_positions.shape != (t, 3):
            raise ValueError(f"root_positions must be ({t}, 3), got {self.root_positions.shape}")
        if self.local_translations is not None:
            self.local_translations = np.asarray(self.local_translations, dtype=np.float64)
            if self.local_translations.shape != (t, j, 3):
                raise ValueError("local_translations must be (T, J, 3)")
        if not self.fps > 0:
            raise ValueError(f"fps must be positive, got {self.fps}")

    @property
    def num_frames(self) -> int:
        return self.local_rotations.shape[0]

    @property
    def duration(self) -> float:
        return self.num_frames / self.fps

    def joint_offsets(self) -> np.ndarray:
        """(T, J, 3) per-frame parent-to-joint offsets (rest offsets unless translations move)."""
        if self.local_translations is not None:
            return self.local_translations
        shape = (self.num_frames, self.skeleton.num_joints, 3)
        return np.broadcast_to(self.skeleton.offsets, shape).copy()

    def slice(self, start: int = 0, stop: int | None = None) -> Motion:
        s = slice(start, stop)
        lt = None if self.local_translations is None else self.local_translations[s]
        return replace(
            self,
            root_positions=self.root_positions[s],
            local_rotations=self.local_rotations[s],
            local_translations=lt,
        )

    def resample(self, fps: float) -> Motion:
        """Resample to `fps`: slerp for rotations, linear for positions; keeps the duration."""
        if abs(fps - self.fps) < 1e-9 * fps or self.num_frames < 2:
            return replace(self, fps=float(fps))
        t_old = np.arange(self.num_frames) / self.fps
        n_new = int(np.floor(t_old[-1] * fps + 1e-6)) + 1
        t_new = np.minimum(np.arange(n_new) / fps, t_old[-1])
        T, J = self.local_rotations.shape[:2]
        rots = np.empty((n_new, J, 3, 3))
        for j in range(J):  # one Slerp per joint; each call is vectorised over frames
            rots[:, j] = Slerp(t_old, Rotation.from_matrix(self.local_rotations[:, j]))(
                t_new
            ).as_matrix()
        root = _lerp(t_old, self.root_positions, t_new)
        lt = None
        if self.local_translations is not None:
            lt = _lerp(t_old, self.local_translations.reshape(T, -1), t_new).reshape(n_new, J, 3)
        return replace(
            self, fps=float(fps), root_positions=root, local_rotations=rots, local_translations=lt
        )


def _lerp(t_old: np.ndarray, values: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    """Linear interpolation of (T, C) values at new times."""
    idx = np.clip(np.searchsorted(t_old, t_new, side="right") - 1, 0, len(t_old) - 2)
    w = ((t_new - t_old[idx]) / (t_old[idx + 1] - t_old[idx]))[:, None]
    return values[idx] * (1 - w) + values[idx + 1] * w
