"""The data catalog (catalog.csv): select clips, load them resampled, retargeted, T-pose dropped."""

from __future__ import annotations

import collections
import csv
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from motionprior.data.io import MotionFormatError, load_motion
from motionprior.data.motion import Motion
from motionprior.data.retarget import to_canonical
from motionprior.data.rigs import load_rig
from motionprior.ops.so3 import rotation_angle

REQUIRED = ("path", "category", "frames", "fps", "skeleton")
CATEGORIES = ("walking", "jumping", "punching", "golf", "other")


@dataclass(frozen=True)
class Clip:
    """One catalog row. `path` and `asf` are relative to the catalog's folder."""

    path: str
    category: str
    frames: int
    fps: float
    skeleton: str
    source: str = ""
    description: str = ""
    license: str = ""
    asf: str = ""
    sha256: str = ""
    take: str = ""

    @property
    def take_id(self) -> str:
        """The recorded performance this file holds (the catalog's `take` column; a CMU trial
        in two formats is one take). Without the column each file is its own take."""
        return self.take or self.key

    @property
    def name(self) -> str:
        return os.path.splitext(os.path.basename(self.path))[0]

    @property
    def key(self) -> str:
        """A unique, readable id: the path without extension, slashes as '/'."""
        return os.path.splitext(self.path)[0]


class Catalog:
    """A list of clips under a data root, with selection and summaries."""

    def __init__(self, root: str | os.PathLike, clips: list[Clip]):
        self.root = Path(root)
        self.clips = clips

    @classmethod
    def read(cls, root: str | os.PathLike, csv_path: str | os.PathLike | None = None) -> Catalog:
        """Read `root/catalog.csv` (or any CSV with its columns; paths relative to the CSV)."""
        csv_path = Path(csv_path) if csv_path else Path(root) / "catalog.csv"
        if not csv_path.exists():
            raise FileNotFoundError(
                f"no catalog at {csv_path}: set data.root / $MOTIONPRIOR_DATA to the data folder"
            )
        with open(csv_path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            missing = [c for c in REQUIRED if c not in (reader.fieldnames or [])]
            if missing:
                raise ValueError(f"{csv_path}: missing columns {missing} (needs {list(REQUIRED)})")
            clips = []
            for n, row in enumerate(reader, start=2):
                try:
                    clips.append(
                        Clip(
                            path=row["path"],
                            category=row["category"],
                            frames=int(row["frames"]),
                            fps=float(row["fps"]),
                            skeleton=row["skeleton"],
                            source=row.get("source", "") or "",
                            description=row.get("description", "") or "",
                            license=row.get("license", "") or "",
                            asf=row.get("asf", "") or "",
                            sha256=row.get("sha256", "") or "",
                            take=row.get("take", "") or "",
                        )
                    )
                except (TypeError, ValueError) as e:
                    raise ValueError(f"{csv_path}:{n}: bad row ({e})") from None
        return cls(csv_path.parent, clips)

    def __len__(self) -> int:
        return len(self.clips)

    def __iter__(self) -> Iterator[Clip]:
        return iter(self.clips)

    def select(
        self,
        category: str | Iterable[str] | None = None,
        skeleton: str | Iterable[str] | None = None,
        source: str | Iterable[str] | None = None,
        exclude: Iterable[str] = (),
        limit: int | None = None,
    ) -> Catalog:
        """Clips matching every given filter (a value or a list of values); `exclude` by key."""

        def as_set(v):
            return None if v is None else ({v} if isinstance(v, str) else set(v))

        cats, skels, srcs, excl = as_set(category), as_set(skeleton), as_set(source), set(exclude)
        out = [
            c
            for c in self.clips
            if (cats is None or c.category in cats)
            and (skels is None or c.skeleton in skels)
            and (srcs is None or c.source in srcs)
            and c.key not in excl
        ]
        return Catalog(self.root, out[:limit] if limit else out)

    def with_takes(self, keys: Iterable[str]) -> set[str]:
        """`keys` and the keys of every other file of their takes (a CMU trial may stand in
        two files): what holding those clips out must hold out."""
        keys = set(keys)
        takes = {c.take_id for c in self.clips if c.key in keys}
        return keys | {c.key for c in self.clips if c.take_id in takes}

    def summary(self) -> str:
        """Clips, frames and seconds by category x skeleton, as a Markdown table."""
        agg: dict[tuple[str, str], list[float]] = collections.defaultdict(lambda: [0, 0, 0.0])
        for c in self.clips:
            a = agg[(c.category, c.skeleton)]
            a[0] += 1
            a[1] += c.frames
            a[2] += c.frames / c.fps
        lines = ["| category | skeleton | clips | frames | seconds |", "|---|---|---:|---:|---:|"]
        tot = [0, 0, 0.0]
        for (cat, sk), (n, fr, sec) in sorted(agg.items()):
            lines.append(f"| {cat} | {sk} | {n} | {fr} | {sec:.1f} |")
            tot = [tot[0] + n, tot[1] + fr, tot[2] + sec]
        lines.append(f"| **all** | | {tot[0]} | {tot[1]} | {tot[2]:.1f} |")
        return "\n".join(lines)

    def load(self, clip: Clip, **kwargs) -> Motion:
        return load_clip(clip, self.root, **kwargs)


def has_tpose_first_frame(motion: Motion, min_jump_deg: float = 20.0, ratio: float = 8.0) -> bool:
    """True when frame 0 is a calibration pose glued onto the clip (cgspeed, iClone exports).

    Detected as a jump: the largest joint rotation change from frame 0 to 1 exceeds
    `min_jump_deg` and is `ratio` times the typical change between the following frames.
    """
    if motion.num_frames < 4:
        return False
    r = motion.local_rotations[: min(motion.num_frames, 32)]
    step = rotation_angle(np.swapaxes(r[:-1], -1, -2) @ r[1:]).max(axis=1)  # (n-1,) per frame
    first = np.degrees(step[0])
    typical = np.degrees(np.median(step[1:]))
    return bool(first > min_jump_deg and first > ratio * max(typical, 0.5))


def load_clip(
    clip: Clip,
    root: str | os.PathLike,
    *,
    fps: float | None = None,
    drop_tpose: bool | str = "auto",
    retarget: bool = True,
) -> Motion:
    """Load one catalog clip: read (rig units), drop a T-pose first frame, resample, retarget.

    fps: target frame rate (None keeps the file's). drop_tpose: "auto" (detect), True, False.
    retarget: return the motion on the canonical body (else the native skeleton).
    """
    root = Path(root)
    rig = load_rig(clip.skeleton)
    path = root / clip.path
    asf = root / clip.asf if clip.asf else None
    units = "auto" if rig.units in ("asf", "auto") else rig.units
    motion = load_motion(path, asf=asf, units=units)
    motion.name = clip.key
    if drop_tpose is True or (drop_tpose == "auto" and has_tpose_first_frame(motion)):
        motion = motion.slice(1)
    if fps is not None:
        motion = motion.resample(fps)
    if retarget:
        motion = to_canonical(motion, rig)
    return motion


__all__ = [
    "Catalog",
    "Clip",
    "load_clip",
    "has_tpose_first_frame",
    "MotionFormatError",
    "CATEGORIES",
]
