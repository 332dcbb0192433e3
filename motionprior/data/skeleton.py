"""The kinematic tree of a motion: joint names, parents, rest offsets (metres), channels."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
DEFAULT_ROOT_CHANNELS = (
    "Xposition",
    "Yposition",
    "Zposition",
    "Zrotation",
    "Yrotation",
    "Xrotation",
)
DEFAULT_JOINT_CHANNELS = ("Zrotation", "Yrotation", "Xrotation")


@dataclass
class Skeleton:
    """A joint tree in topological order (every parent comes before its children).

    joint_names: J names, unique.
    parents:     J parent indices, -1 for the root (exactly one root, at index 0).
    offsets:     (J, 3) rest offset of each joint from its parent, in the parent's frame, metres.
    channels:    per joint, the BVH channel names it carries (kept so that `save_bvh` can write
                 the same layout back); a joint with no rotation channel never rotates.
    end_sites:   joint index -> (3,) offset of its BVH End Site (or ASF bone tip), metres.
    name:        optional rig label (e.g. "cmu-bvh-31").
    """

    joint_names: list[str]
    parents: list[int]
    offsets: np.ndarray
    channels: list[tuple[str, ...]] | None = None
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)
    name: str = ""

    def __post_init__(self) -> None:
        self.offsets = np.asarray(self.offsets, dtype=np.float64).reshape(-1, 3)
        n = len(self.joint_names)
        if len(self.parents) != n or self.offsets.shape[0] != n:
            raise ValueError(
                f"skeleton has {n} names, {len(self.parents)} parents, "
                f"{self.offsets.shape[0]} offsets"
            )
        if n == 0 or self.parents[0] != -1:
            raise ValueError("the root must be joint 0 with parent -1")
        for j, p in enumerate(self.parents[1:], start=1):
            if not 0 <= p < j:
                raise ValueError(f"joint {self.joint_names[j]!r} has parent {p}: not topological")
        if len(set(self.joint_names)) != n:
            raise ValueError("joint names are not unique")
        if self.channels is None:
            self.channels = [DEFAULT_ROOT_CHANNELS] + [DEFAULT_JOINT_CHANNELS] * (n - 1)
        self.end_sites = {
            int(k): np.asarray(v, dtype=np.float64) for k, v in self.end_sites.items()
        }

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    def index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"no joint {name!r} in skeleton {self.name or '(unnamed)'}") from None

    def children(self, j: int) -> list[int]:
        return [c for c, p in enumerate(self.parents) if p == j]

    def depths(self) -> np.ndarray:
        """(J,) depth of each joint in the tree, the root at 0."""
        d = np.zeros(self.num_joints, dtype=np.int64)
        for j, p in enumerate(self.parents[1:], start=1):
            d[j] = d[p] + 1
        return d

    def rotating_joints(self) -> np.ndarray:
        """(J,) bool: joints that carry at least one rotation channel."""
        return np.array([any(c in ROTATION_CHANNELS for c in ch) for ch in self.channels])

    def scaled(self, factor: float) -> Skeleton:
        return Skeleton(
            list(self.joint_names),
            list(self.parents),
            self.offsets * factor,
            list(self.channels),
            {k: v * factor for k, v in self.end_sites.items()},
            self.name,
        )
