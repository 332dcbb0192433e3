"""BVH reader and writer.

Any channel order, 0-6 channels on any joint, End Sites, tabs/CRLF, scientific notation.
Rotation channels are intrinsic Euler angles in the order listed: "Zrotation Xrotation
Yrotation" means R = Rz @ Rx @ Ry. A position channel replaces that axis of the joint's offset.
"""

from __future__ import annotations

import os
import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from motionprior.data.files import atomic_write
from motionprior.data.io.errors import MotionFormatError, read_text
from motionprior.data.io.units import guess_units, longest_chain, unit_scale
from motionprior.data.motion import Motion
from motionprior.data.skeleton import Skeleton

_CHANNELS = {
    "xposition": "Xposition",
    "yposition": "Yposition",
    "zposition": "Zposition",
    "xrotation": "Xrotation",
    "yrotation": "Yrotation",
    "zrotation": "Zrotation",
}
_AXIS = {"X": 0, "Y": 1, "Z": 2}


class _Tokens:
    """(token, line number) stream over the HIERARCHY section."""

    def __init__(self, path: str, lines: list[str], start: int, stop: int):
        self.path = path
        self.items = [(tok, n + 1) for n in range(start, stop) for tok in lines[n].split()]
        self.lines = lines
        self.i = 0

    def peek(self) -> tuple[str, int]:
        if self.i >= len(self.items):
            last = self.items[-1][1] if self.items else 1
            raise MotionFormatError(
                self.path, "unexpected end of HIERARCHY (truncated file?)", last
            )
        return self.items[self.i]

    def next(self) -> tuple[str, int]:
        item = self.peek()
        self.i += 1
        return item

    def expect(self, word: str) -> int:
        tok, line = self.next()
        if tok.upper() != word.upper():
            raise MotionFormatError(self.path, f"expected {word!r}, found {tok!r}", line)
        return line

    def number(self) -> float:
        tok, line = self.next()
        try:
            value = float(tok)
        except ValueError:
            raise MotionFormatError(self.path, f"expected a number, found {tok!r}", line) from None
        if not np.isfinite(value):
            raise MotionFormatError(self.path, f"non-finite number {tok!r}", line)
        return value

    def rest_of_line(self, line: int) -> str:
        """Remaining tokens on `line` joined by spaces (joint names may contain spaces)."""
        words = []
        while self.i < len(self.items) and self.items[self.i][1] == line:
            tok = self.items[self.i][0]
            if tok == "{":
                break
            words.append(tok)
            self.i += 1
        return " ".join(words)


def _parse_joint(tk: _Tokens, parent: int, out: dict) -> None:
    kw, line = tk.next()  # ROOT or JOINT, already checked by the caller
    name = tk.rest_of_line(line)
    if not name:
        raise MotionFormatError(tk.path, f"{kw} without a name", line)
    if name in out["index"]:
        raise MotionFormatError(tk.path, f"duplicate joint name {name!r}", line)
    j = len(out["names"])
    out["index"][name] = j
    out["names"].append(name)
    out["parents"].append(parent)
    out["offsets"].append(np.zeros(3))
    out["channels"].append(())
    tk.expect("{")
    seen_offset = False
    while True:
        tok, line = tk.peek()
        key = tok.upper()
        if key == "OFFSET":
            tk.next()
            out["offsets"][j] = np.array([tk.number(), tk.number(), tk.number()])
            seen_offset = True
        elif key == "CHANNELS":
            tk.next()
            count_tok, cline = tk.next()
            try:
                count = int(count_tok)
            except ValueError:
                raise MotionFormatError(
                    tk.path, f"bad channel count {count_tok!r}", cline
                ) from None
            if not 0 <= count <= 6:
                raise MotionFormatError(tk.path, f"channel count {count} is not 0-6", cline)
            chans = []
            for _ in range(count):
                ctok, cl = tk.next()
                canon = _CHANNELS.get(ctok.lower())
                if canon is None:
                    raise MotionFormatError(tk.path, f"unknown channel name {ctok!r}", cl)
                if canon in chans:
                    raise MotionFormatError(tk.path, f"channel {ctok!r} listed twice", cl)
                chans.append(canon)
            out["channels"][j] = tuple(chans)
        elif key in ("JOINT", "ROOT"):
            if key == "ROOT":
                raise MotionFormatError(tk.path, "ROOT inside another joint", line)
            _parse_joint(tk, j, out)
        elif key == "END":
            tk.next()
            tk.expect("SITE")
            tk.expect("{")
            tk.expect("OFFSET")
            out["end_sites"][j] = np.array([tk.number(), tk.number(), tk.number()])
            tk.expect("}")
        elif tok == "}":
            tk.next()
            if not seen_offset:
                raise MotionFormatError(tk.path, f"joint {name!r} has no OFFSET", line)
            return
        else:
            raise MotionFormatError(tk.path, f"unexpected {tok!r} in joint {name!r}", line)


def _parse_header_value(path: str, lines: list[str], n: int, label: str) -> tuple[str, int]:
    """The value after `label:` on line n (0-based), skipping blank lines."""
    while n < len(lines) and not lines[n].strip():
        n += 1
    if n >= len(lines):
        raise MotionFormatError(path, f"missing '{label}:' line (truncated file?)", len(lines))
    text = lines[n].strip()
    head, sep, value = text.partition(":")
    if not sep or " ".join(head.split()).lower() != label.lower():
        raise MotionFormatError(path, f"expected '{label}:', found {text[:40]!r}", n + 1)
    return value.strip(), n


def read_bvh(path: str | os.PathLike, units: str | float = "auto") -> Motion:
    """Read a BVH file into a Motion in metres. `units`: "auto", a name in UNITS, or metres/unit."""
    path = os.fspath(path)
    lines = read_text(path)
    first = next(i for i, ln in enumerate(lines) if ln.strip())
    if lines[first].split()[0].upper() != "HIERARCHY":
        raise MotionFormatError(path, "not a BVH file: first line is not HIERARCHY", first + 1)
    motion_at = next((i for i, ln in enumerate(lines) if ln.strip().upper() == "MOTION"), None)
    tk = _Tokens(path, lines, first + 1, len(lines) if motion_at is None else motion_at)
    out: dict = {
        "names": [],
        "parents": [],
        "offsets": [],
        "channels": [],
        "end_sites": {},
        "index": {},
    }
    tok, line = tk.peek()
    if tok.upper() != "ROOT":
        raise MotionFormatError(path, f"expected ROOT, found {tok!r}", line)
    _parse_joint(tk, -1, out)
    if tk.i < len(tk.items):
        tok, line = tk.items[tk.i]
        raise MotionFormatError(path, f"unexpected {tok!r} after the root joint", line)
    if motion_at is None:
        raise MotionFormatError(path, "no MOTION section after the hierarchy", len(lines))

    value, n = _parse_header_value(path, lines, motion_at + 1, "Frames")
    try:
        n_frames = int(value)
    except ValueError:
        raise MotionFormatError(path, f"bad frame count {value!r}", n + 1) from None
    if n_frames < 0:
        raise MotionFormatError(path, f"negative frame count {n_frames}", n + 1)
    value, n = _parse_header_value(path, lines, n + 1, "Frame Time")
    try:
        frame_time = float(value)
    except ValueError:
        raise MotionFormatError(path, f"bad frame time {value!r}", n + 1) from None
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise MotionFormatError(path, f"frame time must be positive, got {value!r}", n + 1)
    data = _parse_values(path, lines, n + 1, n_frames, sum(len(c) for c in out["channels"]))

    fps = 1.0 / frame_time
    if abs(fps - round(fps)) < 0.01:
        fps = float(round(fps))
    return _build_motion(path, out, data, fps, units)


def _parse_values(
    path: str, lines: list[str], start: int, n_frames: int, n_chan: int
) -> np.ndarray:
    """(n_frames, n_chan) motion values; every inconsistency is reported with its line."""
    rows = [(i + 1, ln) for i, ln in enumerate(lines[start:], start=start) if ln.strip()]
    if len(rows) != n_frames:
        where = rows[-1][0] if rows else start
        raise MotionFormatError(
            path, f"header says Frames: {n_frames} but {len(rows)} motion lines follow", where
        )
    if n_frames == 0:
        return np.zeros((0, n_chan))
    tokens = [ln.split() for _, ln in rows]
    for (lineno, _), tok in zip(rows, tokens, strict=True):
        if len(tok) != n_chan:
            raise MotionFormatError(
                path,
                f"{len(tok)} values on a motion line, the hierarchy has {n_chan} channels",
                lineno,
            )
    try:
        data = np.array(tokens, dtype=np.float64)
    except ValueError:
        for (lineno, _), tok in zip(rows, tokens, strict=True):
            for t in tok:
                try:
                    float(t)
                except ValueError:
                    raise MotionFormatError(path, f"non-numeric value {t!r}", lineno) from None
        raise  # unreachable: some token failed above
    bad = ~np.isfinite(data)
    if bad.any():
        r = int(np.argmax(bad.any(axis=1)))
        raise MotionFormatError(path, f"non-finite value (NaN or inf) in frame {r + 1}", rows[r][0])
    return data


def _build_motion(path: str, h: dict, data: np.ndarray, fps: float, units: str | float) -> Motion:
    names, parents, channels = h["names"], h["parents"], h["channels"]
    offsets = np.array(h["offsets"]).reshape(-1, 3)
    T, J = data.shape[0], len(names)
    rot = np.broadcast_to(np.eye(3), (T, J, 3, 3)).copy()
    trans = np.broadcast_to(offsets, (T, J, 3)).copy()
    has_pos = np.zeros(J, dtype=bool)
    col = 0
    by_order: dict[str, list[tuple[int, list[int]]]] = {}
    for j, chans in enumerate(channels):
        rot_cols, order = [], ""
        for c in chans:
            if c.endswith("position"):
                trans[:, j, _AXIS[c[0]]] = data[:, col]
                has_pos[j] = True
            else:
                rot_cols.append(col)
                order += c[0]
            col += 1
        if order:
            by_order.setdefault(order, []).append((j, rot_cols))
    for order, items in by_order.items():  # one scipy call per distinct rotation order
        js = [j for j, _ in items]
        angles = data[:, [c for _, cols in items for c in cols]].reshape(T, len(js), len(order))
        if T:
            mats = Rotation.from_euler(
                order, angles.reshape(-1, len(order)), degrees=True
            ).as_matrix()
            rot[:, js] = mats.reshape(T, len(js), 3, 3)

    # Non-root translation channels that never move are folded into the offsets.
    moving = np.zeros(J, dtype=bool)
    for j in np.flatnonzero(has_pos):
        if j == 0 or T == 0:
            continue
        if np.abs(trans[:, j] - trans[0, j]).max() > 1e-6 * max(1.0, np.abs(trans[0, j]).max()):
            moving[j] = True
        else:
            offsets[j] = trans[0, j]
    start = int(np.flatnonzero(moving)[-1]) if moving.any() else 0
    if units == "auto":
        units = guess_units(longest_chain(parents, offsets, start))
    s = unit_scale(units)
    skel = Skeleton(
        names, parents, offsets * s, channels, {k: v * s for k, v in h["end_sites"].items()}
    )
    root = trans[:, 0] * s
    lt = None
    if moving.any():
        lt = np.broadcast_to(offsets * s, (T, J, 3)).copy()
        lt[:, moving] = trans[:, moving] * s
    name = os.path.splitext(os.path.basename(path))[0]
    return Motion(name, fps, skel, root, rot, lt)


def save_bvh(motion: Motion, path: str | os.PathLike, units: str | float = "cm") -> None:
    """Write `motion` as BVH in `units` (default cm); `read_bvh` reads back the same motion.

    Each joint keeps its own channel layout (`skeleton.channels`), completed to three rotation
    channels, with position channels added where its translation moves. The file is written
    to a temporary name and renamed, so an interrupted write never leaves half a file.
    """
    path = os.fspath(path)
    s = unit_scale(units)
    skel = motion.skeleton
    T, J = motion.num_frames, skel.num_joints
    moving = np.zeros(J, dtype=bool)
    if motion.local_translations is not None:
        dev = np.abs(motion.local_translations - skel.offsets).max(axis=(0, 2))
        moving = dev > 1e-9
    moving[0] = bool(np.abs(motion.root_positions - skel.offsets[0]).max() > 1e-12) or any(
        c.endswith("position") for c in (skel.channels[0] if skel.channels else ())
    )
    trans = motion.joint_offsets().copy() if T else np.zeros((0, J, 3))
    trans[:, 0] = motion.root_positions

    layouts, orders = [], []
    for j in range(J):
        # Keep the joint's own channel layout; add only what it lacks: missing rotation axes
        # (appended), and position channels (prepended) where its translation moves.
        old = list(skel.channels[j]) if skel.channels else []
        chans = old + [f"{a}rotation" for a in "ZYX" if f"{a}rotation" not in old]
        if moving[j]:
            chans = [f"{a}position" for a in "XYZ" if f"{a}position" not in old] + chans
        layouts.append(chans)
        orders.append("".join(c[0] for c in chans if c.endswith("rotation")))

    out = ["HIERARCHY"]
    children = [[] for _ in range(J)]
    for j, p in enumerate(skel.parents):
        if p >= 0:
            children[p].append(j)

    def fmt(v: np.ndarray) -> str:
        return " ".join(f"{x:.10g}" for x in v)

    def write(j: int, depth: int) -> None:
        ind = "\t" * depth
        out.append(f"{ind}{'ROOT' if j == 0 else 'JOINT'} {skel.joint_names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET {fmt(skel.offsets[j] / s)}")
        out.append(f"{ind}\tCHANNELS {len(layouts[j])} {' '.join(layouts[j])}")
        for c in children[j]:
            write(c, depth + 1)
        if j in skel.end_sites:
            end = fmt(skel.end_sites[j] / s)
            out.extend([f"{ind}\tEnd Site", f"{ind}\t{{", f"{ind}\t\tOFFSET {end}", f"{ind}\t}}"])
        out.append(f"{ind}}}")

    write(0, 0)
    # The DFS order of the file must be the skeleton's order for a faithful round trip.
    dfs: list[int] = []
    stack = [0]
    while stack:
        j = stack.pop()
        dfs.append(j)
        stack.extend(reversed(children[j]))
    if dfs != list(range(J)):
        raise ValueError("skeleton joints are not in depth-first order; cannot write BVH")

    cols = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gimbal lock: the angles still give the same matrix
        for j in range(J):
            eul = (
                Rotation.from_matrix(motion.local_rotations[:, j]).as_euler(orders[j], degrees=True)
                if T
                else np.zeros((0, 3))
            )
            k = 0
            for c in layouts[j]:
                if c.endswith("position"):
                    cols.append(trans[:, j, _AXIS[c[0]], None] / s)
                else:
                    cols.append(eul[:, k, None])
                    k += 1
    values = np.concatenate(cols, axis=1) if cols else np.zeros((T, 0))
    out += ["MOTION", f"Frames: {T}", f"Frame Time: {1.0 / motion.fps:.10g}"]
    out += [fmt(row) for row in values]
    atomic_write(path, "\n".join(out) + "\n")
