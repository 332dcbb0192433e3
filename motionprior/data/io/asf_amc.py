"""Acclaim ASF (skeleton) and AMC (motion) reader, as used by the CMU mocap database.

Joints are the ASF bones (plus the root), each placed at the start of its bone, so a joint's
offset is its parent bone's `direction * length`; the tip of a leaf bone is an End Site.
Rotations are expressed in world-aligned joint frames: a bone with `axis` C and AMC dof
rotation M has local rotation C M C^-1, the same convention as CMU's BVH conversions.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from motionprior.data.io.errors import MotionFormatError, read_text
from motionprior.data.io.units import unit_scale
from motionprior.data.motion import Motion
from motionprior.data.skeleton import Skeleton

_DOFS = ("tx", "ty", "tz", "rx", "ry", "rz")


@dataclass
class _Bone:
    name: str
    direction: np.ndarray
    length: float
    axis: np.ndarray  # (3, 3) C: bone frame -> world-aligned frame
    dof: tuple[str, ...]
    line: int
    parent: str | None = None
    children: list[str] = field(default_factory=list)


@dataclass
class AsfSkeleton:
    path: str
    length_unit: float  # value of `:units length`, 1.0 if absent
    degrees: bool
    root_order: tuple[str, ...]
    root_axis: np.ndarray
    root_position: np.ndarray
    bones: dict[str, _Bone]
    order: list[str]  # root first, then bones depth-first


def _floats(path: str, toks: list[str], line: int, n: int, what: str) -> np.ndarray:
    if len(toks) < n:
        raise MotionFormatError(path, f"{what} needs {n} numbers, found {len(toks)}", line)
    try:
        v = np.array([float(t) for t in toks[:n]])
    except ValueError:
        raise MotionFormatError(
            path, f"non-numeric value in {what}: {' '.join(toks)}", line
        ) from None
    if not np.isfinite(v).all():
        raise MotionFormatError(path, f"non-finite value in {what}", line)
    return v


def _axis_matrix(path: str, toks: list[str], line: int, degrees: bool) -> np.ndarray:
    angles = _floats(path, toks, line, 3, "axis")
    order = toks[3].lower() if len(toks) > 3 else "xyz"
    if sorted(order) != ["x", "y", "z"]:
        raise MotionFormatError(path, f"bad axis order {toks[3]!r}", line)
    # ASF angles are applied in the listed order about fixed axes: "XYZ" -> Rz Ry Rx.
    vals = [angles["xyz".index(a)] for a in order]
    return Rotation.from_euler(order, vals, degrees=degrees).as_matrix()


def read_asf(path: str | os.PathLike) -> AsfSkeleton:
    path = os.fspath(path)
    lines = read_text(path)
    section = None
    length_unit, degrees = 1.0, True
    root_order: tuple[str, ...] = ("tx", "ty", "tz", "rx", "ry", "rz")
    root_axis_line: tuple[list[str], int] = (["0", "0", "0", "XYZ"], 0)
    root_orientation = np.zeros(3)
    root_position = np.zeros(3)
    bones: dict[str, _Bone] = {}
    cur: dict | None = None
    hierarchy: list[tuple[list[str], int]] = []
    seen = set()
    for n, raw in enumerate(lines, start=1):
        s = raw.split("#", 1)[0].strip()
        if not s:
            continue
        toks = s.split()
        if toks[0].startswith(":"):
            section = toks[0][1:].lower()
            seen.add(section)
            continue
        key = toks[0].lower()
        if section == "units":
            if key == "length":
                length_unit = float(_floats(path, toks[1:], n, 1, "length unit")[0])
                if length_unit <= 0:
                    raise MotionFormatError(path, "length unit must be positive", n)
            elif key == "angle":
                degrees = toks[1].lower().startswith("deg") if len(toks) > 1 else True
        elif section == "root":
            if key == "order":
                root_order = tuple(t.lower() for t in toks[1:])
                if sorted(root_order) != sorted(set(root_order)) or not set(root_order) <= set(
                    _DOFS
                ):
                    raise MotionFormatError(path, f"bad root order {' '.join(toks[1:])}", n)
            elif key == "axis":
                root_axis_line = (["0", "0", "0", toks[1] if len(toks) > 1 else "XYZ"], n)
            elif key == "orientation":
                root_orientation = _floats(path, toks[1:], n, 3, "root orientation")
            elif key == "position":
                root_position = _floats(path, toks[1:], n, 3, "root position")
        elif section == "bonedata":
            if key == "begin":
                cur = {"line": n, "dof": ()}
            elif key == "end":
                if cur is None or "name" not in cur:
                    raise MotionFormatError(path, "bone without a name", n)
                for need in ("direction", "length"):
                    if need not in cur:
                        raise MotionFormatError(
                            path, f"bone {cur['name']!r} has no {need}", cur["line"]
                        )
                if cur["name"] in bones or cur["name"] == "root":
                    raise MotionFormatError(
                        path, f"duplicate bone name {cur['name']!r}", cur["line"]
                    )
                d = cur["direction"]
                norm = np.linalg.norm(d)
                bones[cur["name"]] = _Bone(
                    cur["name"],
                    d / norm if norm > 0 else d,
                    cur["length"],
                    cur.get("axis", np.eye(3)),
                    cur["dof"],
                    cur["line"],
                )
                cur = None
            elif cur is None:
                raise MotionFormatError(path, f"{toks[0]!r} outside begin/end", n)
            elif key == "name":
                cur["name"] = toks[1] if len(toks) > 1 else ""
            elif key == "direction":
                cur["direction"] = _floats(path, toks[1:], n, 3, "direction")
            elif key == "length":
                cur["length"] = float(_floats(path, toks[1:], n, 1, "length")[0])
            elif key == "axis":
                cur["axis_toks"] = (toks[1:], n)
            elif key == "dof":
                dof = tuple(t.lower() for t in toks[1:])
                bad = [d for d in dof if d not in _DOFS]
                if bad:
                    raise MotionFormatError(path, f"unsupported dof {bad[0]!r}", n)
                cur["dof"] = dof
            if cur is not None and "axis_toks" in cur:
                toks_a, na = cur.pop("axis_toks")
                cur["axis"] = _axis_matrix(path, toks_a, na, degrees)
        elif section == "hierarchy":
            if key not in ("begin", "end"):
                hierarchy.append((toks, n))
    for need in ("root", "bonedata", "hierarchy"):
        if need not in seen:
            raise MotionFormatError(path, f"no :{need} section", len(lines))
    for name, bone in bones.items():
        if any(d.startswith("t") for d in bone.dof):
            raise MotionFormatError(
                path, f"bone {name!r}: translation dofs are not supported", bone.line
            )
    for toks, n in hierarchy:
        parent = toks[0]
        if parent != "root" and parent not in bones:
            raise MotionFormatError(path, f"hierarchy names unknown bone {parent!r}", n)
        for child in toks[1:]:
            if child not in bones:
                raise MotionFormatError(path, f"hierarchy names unknown bone {child!r}", n)
            if bones[child].parent is not None:
                raise MotionFormatError(path, f"bone {child!r} has two parents", n)
            bones[child].parent = parent
            if parent != "root":
                bones[parent].children.append(child)
    roots = [b for b in bones.values() if b.parent == "root"]
    order = ["root"]
    stack = list(reversed(roots))
    while stack:
        b = stack.pop()
        order.append(b.name)
        stack.extend(reversed([bones[c] for c in b.children]))
    orphans = [b.name for b in bones.values() if b.name not in order]
    if orphans:
        raise MotionFormatError(
            path, f"bone {orphans[0]!r} is not in the hierarchy", bones[orphans[0]].line
        )
    axis_toks, axis_line = root_axis_line
    root_axis = _axis_matrix(path, [*map(str, root_orientation), axis_toks[3]], axis_line, degrees)
    return AsfSkeleton(
        path, length_unit, degrees, root_order, root_axis, root_position, bones, order
    )


def asf_to_skeleton(asf: AsfSkeleton, scale: float) -> Skeleton:
    """Joint-based skeleton (metres): joint = bone start; offsets in world-aligned frames."""
    index = {name: i for i, name in enumerate(asf.order)}
    parents, offsets, channels, ends = [-1], [np.zeros(3)], [], {}
    channels.append(tuple(_channel_name(d) for d in asf.root_order))
    for name in asf.order[1:]:
        b = asf.bones[name]
        parents.append(index[b.parent])
        if b.parent == "root":
            offsets.append(np.zeros(3))
        else:
            pb = asf.bones[b.parent]
            offsets.append(pb.direction * pb.length * scale)
        channels.append(tuple(_channel_name(d) for d in b.dof))
        if not b.children:
            ends[index[name]] = b.direction * b.length * scale
    return Skeleton(list(asf.order), parents, np.array(offsets), channels, ends)


def _channel_name(dof: str) -> str:
    return f"{dof[1].upper()}{'position' if dof[0] == 't' else 'rotation'}"


def read_amc(
    path: str | os.PathLike, asf: str | os.PathLike | None = None, units: str | float = "asf"
) -> Motion:
    """Read an AMC motion with its ASF skeleton (found beside it when `asf` is None).

    units: "asf" (the ASF's `length` unit, 1/length inch per unit, as CMU uses) or any
    value accepted by `unit_scale`. AMC has no frame rate; CMU captures at 120 Hz.
    """
    path = os.fspath(path)
    asf_path = os.fspath(asf) if asf is not None else find_asf(path)
    sk = read_asf(asf_path)
    scale = 0.0254 / sk.length_unit if units == "asf" else unit_scale(units)
    lines = read_text(path)
    degrees = sk.degrees
    frames: list[dict[str, tuple[list[str], int]]] = []
    numbers: list[int] = []
    for n, raw in enumerate(lines, start=1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        if s.startswith(":"):
            if s.upper().startswith(":DEG"):
                degrees = True
            elif s.upper().startswith(":RAD"):
                degrees = False
            continue
        toks = s.split()
        if len(toks) == 1 and toks[0].isdigit():
            numbers.append(int(toks[0]))
            if len(numbers) > 1 and numbers[-1] != numbers[-2] + 1:
                raise MotionFormatError(path, f"frame {numbers[-1]} follows frame {numbers[-2]}", n)
            frames.append({})
            continue
        if not frames:
            raise MotionFormatError(path, f"bone line before the first frame number: {s[:40]!r}", n)
        name = toks[0]
        if name != "root" and name not in sk.bones:
            raise MotionFormatError(path, f"bone {name!r} is not in the ASF {asf_path}", n)
        if name in frames[-1]:
            raise MotionFormatError(path, f"bone {name!r} appears twice in frame {numbers[-1]}", n)
        frames[-1][name] = (toks[1:], n)
    if not frames:
        raise MotionFormatError(path, "no frames", len(lines))
    T, J = len(frames), len(sk.order)
    dofs = {"root": sk.root_order, **{b: sk.bones[b].dof for b in sk.bones}}
    values = {name: np.zeros((T, len(d))) for name, d in dofs.items()}
    for t, fr in enumerate(frames):
        for name, (toks, n) in fr.items():
            want = len(dofs[name])
            if len(toks) != want:
                raise MotionFormatError(
                    path, f"bone {name!r} has {len(toks)} values, its ASF dof has {want}", n
                )
            values[name][t] = _floats(path, toks, n, want, f"bone {name!r}")
    skel = asf_to_skeleton(sk, scale)
    rot = np.broadcast_to(np.eye(3), (T, J, 3, 3)).copy()
    for j, name in enumerate(sk.order):
        d = dofs[name]
        r_idx = [i for i, x in enumerate(d) if x.startswith("r")]
        if not r_idx:
            continue
        order = "".join(d[i][1] for i in r_idx)  # applied in the listed order about fixed axes
        m = Rotation.from_euler(order, values[name][:, r_idx], degrees=degrees).as_matrix()
        c = sk.root_axis if name == "root" else sk.bones[name].axis
        rot[:, j] = c @ m @ c.T
    root = np.broadcast_to(sk.root_position, (T, 3)).copy()
    for i, x in enumerate(sk.root_order):
        if x.startswith("t"):
            root[:, "xyz".index(x[1])] = values["root"][:, i]
    name = os.path.splitext(os.path.basename(path))[0]
    return Motion(name, 120.0, skel, root * scale, rot)


def find_asf(amc_path: str) -> str:
    """The ASF beside an AMC: `<subject>.asf` for `<subject>_<trial>.amc`, else the only one."""
    folder = os.path.dirname(os.path.abspath(amc_path))
    stem = os.path.splitext(os.path.basename(amc_path))[0]
    candidates = [stem.split("_")[0] + ".asf", stem + ".asf"]
    for c in candidates:
        for f in os.listdir(folder):
            if f.lower() == c.lower():
                return os.path.join(folder, f)
    asfs = [f for f in os.listdir(folder) if f.lower().endswith(".asf")]
    if len(asfs) == 1:
        return os.path.join(folder, asfs[0])
    raise MotionFormatError(
        amc_path,
        f"no ASF skeleton found beside it (looked for {candidates[0]}); give the skeleton "
        "file: asf=<file.asf> (motionprior-reconstruct), --asf (motionprior-view) or "
        "load_motion(..., asf=...)",
    )
