"""Markersets (conf/markerset/*.yaml): virtual markers rigidly attached to joints.

A marker is a joint plus a local offset; per frame it gives a position (the offset carried by
the joint) and an orientation (the joint's global rotation). Markersets name canonical joints
and resolve on the canonical skeleton, or on a native one through its rig's joint map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import yaml
from torch import nn

from motionprior.data.motion import Motion
from motionprior.data.paths import config_dir
from motionprior.data.rigs import Rig
from motionprior.data.skeleton import Skeleton
from motionprior.ops.kinematics import ForwardKinematics


@dataclass(frozen=True)
class Marker:
    name: str
    part: str
    joint: str  # canonical joint name
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Markerset:
    name: str
    markers: tuple[Marker, ...]

    @property
    def names(self) -> list[str]:
        return [m.name for m in self.markers]

    def __len__(self) -> int:
        return len(self.markers)

    def resolve(self, skeleton: Skeleton, rig: Rig | None = None) -> MarkerLayer:
        """A module computing these markers from FK output of `skeleton`.

        With `rig`, canonical joint names are mapped to the rig's native joints (markers on a
        joint that is static in that rig are refused).
        """
        joints = []
        for m in self.markers:
            name = m.joint
            if rig is not None:
                name = rig.native(m.joint)
                if name is None:
                    raise KeyError(
                        f"marker {m.name}: joint {m.joint} has no native joint in {rig.name}"
                    )
            joints.append(skeleton.index(name))
        return MarkerLayer(joints, np.array([m.offset for m in self.markers]))


def markerset_from_dict(cfg: dict) -> Markerset:
    """A Markerset from the YAML layout {name, parts: {part: {marker: {joint, offset}}}}."""
    if cfg.get("physical"):
        raise ValueError(
            f"markerset {cfg.get('name')} is a physical marker set (skin labels): read it with "
            "motionprior.recon.physical_markers.load_physical_markerset"
        )
    markers = []
    for part, entries in cfg["parts"].items():
        for name, spec in entries.items():
            off = tuple(float(x) for x in spec.get("offset", (0.0, 0.0, 0.0)))
            if len(off) != 3:
                raise ValueError(
                    f"markerset {cfg['name']}: marker {name} offset must have 3 numbers"
                )
            markers.append(Marker(name, part, spec["joint"], off))
    if len({m.name for m in markers}) != len(markers):
        raise ValueError(f"markerset {cfg['name']}: duplicate marker names")
    return Markerset(cfg["name"], tuple(markers))


def load_markerset(name: str) -> Markerset:
    path = config_dir() / "markerset" / f"{name}.yaml"
    if not path.exists():
        known = sorted(p.stem for p in path.parent.glob("*.yaml"))
        raise KeyError(f"unknown markerset {name!r}; known: {known}")
    return markerset_from_dict(yaml.safe_load(path.read_text()))


class MarkerLayer(nn.Module):
    """(positions (..., J, 3), rotations (..., J, 3, 3)) -> markers (..., M, 3), (..., M, 3, 3)."""

    def __init__(self, joints: list[int], offsets: np.ndarray):
        super().__init__()
        self.register_buffer("joints", torch.as_tensor(joints, dtype=torch.long), persistent=False)
        self.register_buffer(
            "offsets", torch.as_tensor(offsets, dtype=torch.float64), persistent=False
        )

    def forward(
        self, positions: torch.Tensor, rotations: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        rot = rotations[..., self.joints, :, :]
        off = self.offsets.to(rot.dtype)
        pos = positions[..., self.joints, :] + (rot @ off.unsqueeze(-1))[..., 0]
        return pos, rot


def synthesize_markers(
    motion: Motion, markerset: Markerset, rig: Rig | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Marker trajectories of a motion: positions (T, M, 3) metres, orientations (T, M, 3, 3)."""
    fk = ForwardKinematics(motion.skeleton)
    lt = None if motion.local_translations is None else torch.as_tensor(motion.local_translations)
    pos, rot = fk(
        torch.as_tensor(motion.root_positions), torch.as_tensor(motion.local_rotations), lt
    )
    mp, mr = markerset.resolve(motion.skeleton, rig)(pos, rot)
    return mp.numpy(), mr.numpy()
