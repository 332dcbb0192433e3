"""Canonical motion databases: catalog selections loaded, retargeted, resampled and cached.

Loading and retargeting the whole catalog takes about a minute; every evaluation job needs it,
so each clip's canonical motion is cached on disk (rotation vectors, float64), keyed by the
clip's content hash, the frame rate, the rig config and the source of the code that builds
it. A cache file is written atomically; a stale or corrupt one is simply rebuilt.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation
from tqdm.auto import tqdm

from motionprior.data import canonical
from motionprior.data.catalog import Catalog, Clip
from motionprior.data.files import atomic_path, code_hash
from motionprior.data.motion import Motion
from motionprior.data.rigs import rig_dir
from motionprior.data.skeleton import Skeleton

CACHE_FORMAT = 1


def rig_hash(name: str) -> str:
    """12 hex digits of the SHA-1 of conf/rig/<name>.yaml ("none" where there is no such
    file: loading the clip then fails with the rig's own message)."""
    path = rig_dir() / f"{name}.yaml"
    return hashlib.sha1(path.read_bytes()).hexdigest()[:12] if path.is_file() else "none"


def motion_sources() -> list[Path]:
    """The source of every module a canonical motion depends on (the retargeting, the
    readers, the SO(3) and kinematics ops they call): editing any of it invalidates the
    cache by itself."""
    root = Path(__file__).parent  # motionprior/data
    names = ["canonical.py", "retarget.py", "rigs.py", "catalog.py", "motion.py", "skeleton.py"]
    ops = sorted((root.parent / "ops").glob("*.py"))
    return [root / n for n in names] + sorted((root / "io").glob("*.py")) + ops


@lru_cache(maxsize=1)
def _code_hash() -> str:
    return code_hash(motion_sources())


def clip_cache_key(catalog: Catalog, clip: Clip, fps: float | None) -> str:
    """Content hash of everything the canonical motion depends on."""
    path = catalog.root / clip.path
    st = path.stat()
    content = getattr(clip, "sha256", "") or f"{st.st_size}:{st.st_mtime_ns}"
    parts = [
        clip.path,
        content,
        str(fps),
        rig_hash(clip.skeleton),
        _code_hash(),
        str(CACHE_FORMAT),
    ]
    if clip.asf:
        asf = catalog.root / clip.asf
        parts.append(f"{asf.stat().st_size}:{asf.stat().st_mtime_ns}")
    return hashlib.sha1("|".join(parts).encode()).hexdigest()[:20]


def _save(path: Path, m: Motion) -> None:
    rotvec = Rotation.from_matrix(m.local_rotations.reshape(-1, 3, 3)).as_rotvec()
    with atomic_path(path, ".npz") as tmp:
        np.savez(
            tmp,
            rotvec=rotvec.reshape(m.num_frames, -1, 3),
            root=m.root_positions,
            offsets=m.skeleton.offsets,
            ends=json.dumps({int(k): v.tolist() for k, v in m.skeleton.end_sites.items()}),
            fps=m.fps,
            name=m.name,
        )


def _load(path: Path) -> Motion:
    with np.load(path) as z:
        T = z["rotvec"].shape[0]
        rots = Rotation.from_rotvec(z["rotvec"].reshape(-1, 3)).as_matrix().reshape(T, -1, 3, 3)
        ends = {int(k): np.array(v) for k, v in json.loads(str(z["ends"])).items()}
        skel = Skeleton(
            list(canonical.JOINTS), list(canonical.PARENTS), z["offsets"], None, ends, "canonical"
        )
        return Motion(str(z["name"]), float(z["fps"]), skel, z["root"], rots)


def load_canonical(
    catalog: Catalog,
    clips: Sequence[Clip],
    fps: float | None,
    cache_dir: str | os.PathLike | None = None,
    progress: bool = True,
) -> list[Motion]:
    """Canonical motions of `clips` at `fps` (T-pose frames dropped), from the cache when valid."""
    cache = Path(cache_dir) if cache_dir else None
    if cache:
        cache.mkdir(parents=True, exist_ok=True)
    out = []
    for clip in tqdm(clips, desc="loading clips", disable=not progress, leave=False):
        path = cache / f"{clip_cache_key(catalog, clip, fps)}.npz" if cache else None
        motion = None
        if path is not None and path.exists():
            try:
                motion = _load(path)
            except (OSError, ValueError, KeyError):
                motion = None  # corrupt or old: rebuild below
        if motion is None:
            motion = catalog.load(clip, fps=fps)
            if path is not None:
                _save(path, motion)
        motion.name = clip.key
        out.append(motion)
    return out
