"""Malformed motion files raise MotionFormatError naming the file and the line; nothing else."""

from __future__ import annotations

import os
import re
import shutil

import numpy as np
import pytest

from motionprior.data.io import MotionFormatError, load_motion
from tests.samples import SMALL_AMC, SMALL_BVH


def bvh_lines(data_dir) -> list[str]:
    return (data_dir / SMALL_BVH).read_text().splitlines()


def motion_start(lines: list[str]) -> int:
    """0-based index of the first motion-data line."""
    return next(i for i, ln in enumerate(lines) if ln.strip().startswith("Frame Time")) + 1


def first_line_with(lines: list[str], text: str) -> int:
    return next(i for i, ln in enumerate(lines) if text in ln)


def edit(lines: list[str], index: int, new: str) -> list[str]:
    out = list(lines)
    out[index] = new
    return out


def bvh_cases(lines: list[str]) -> dict:
    """case -> (file text, 1-based line the error must name, words the message must contain)."""
    ms = motion_start(lines)
    k = ms + 10  # some motion line
    vals = lines[k].split()
    chan = first_line_with(lines, "CHANNELS 3")
    spine = first_line_with(lines, "JOINT Spine")
    frames = first_line_with(lines, "Frames:")
    motion = first_line_with(lines, "MOTION")
    return {
        "truncated mid-hierarchy": ("\n".join(lines[: spine + 3]), spine + 3, "HIERARCHY"),
        "truncated mid-motion": ("\n".join(lines[:k] + [" ".join(vals[:7])]), None, "Frames"),
        "missing MOTION": ("\n".join(lines[:motion]), None, "MOTION"),
        "frames count": ("\n".join(edit(lines, frames, "Frames: 999")), None, "999"),
        "wrong value count": ("\n".join(edit(lines, k, " ".join(vals[:-1]))), k + 1, "values"),
        "non-numeric": (
            "\n".join(edit(lines, k, " ".join(vals[:5] + ["abc"] + vals[6:]))),
            k + 1,
            "abc",
        ),
        "NaN": ("\n".join(edit(lines, k, " ".join(vals[:5] + ["nan"] + vals[6:]))), k + 1, "NaN"),
        "inf": ("\n".join(edit(lines, k, " ".join(vals[:5] + ["-inf"] + vals[6:]))), k + 1, "inf"),
        "unknown channel": (
            "\n".join(edit(lines, chan, lines[chan].replace("Xrotation", "Wrotation"))),
            chan + 1,
            "Wrotation",
        ),
        "duplicate joint": (
            "\n".join(edit(lines, spine, lines[spine].replace("JOINT Spine", "JOINT LowerBack"))),
            spine + 1,
            "duplicate",
        ),
        "bad frame time": (
            "\n".join(edit(lines, frames + 1, "Frame Time: zero")),
            frames + 2,
            "frame time",
        ),
        "not a BVH": ("hello world\n1 2 3\n", 1, "HIERARCHY"),
    }


CASES = [
    "truncated mid-hierarchy",
    "truncated mid-motion",
    "missing MOTION",
    "frames count",
    "wrong value count",
    "non-numeric",
    "NaN",
    "inf",
    "unknown channel",
    "duplicate joint",
    "bad frame time",
    "not a BVH",
]


def check(path, err: MotionFormatError, line: int | None, word: str) -> None:
    msg = str(err)
    assert str(path) in msg
    assert word.lower() in msg.lower(), msg
    assert re.search(r":\d+: ", msg), f"no line number in: {msg}"
    if line is not None:
        assert err.line == line, msg


@pytest.mark.parametrize("case", CASES)
def test_malformed_bvh(data_dir, tmp_path, case):
    text, line, word = bvh_cases(bvh_lines(data_dir))[case]
    path = tmp_path / "bad.bvh"
    path.write_text(text)
    with pytest.raises(MotionFormatError) as e:
        load_motion(path)
    check(path, e.value, line, word)


def test_empty_and_binary_files(tmp_path):
    empty = tmp_path / "empty.bvh"
    empty.write_bytes(b"")
    with pytest.raises(MotionFormatError, match="empty") as e:
        load_motion(empty)
    assert str(empty) in str(e.value)
    garbage = tmp_path / "garbage.bvh"
    garbage.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(MotionFormatError, match="binary") as e:
        load_motion(garbage)
    assert str(garbage) in str(e.value)
    amc = tmp_path / "garbage.amc"
    amc.write_bytes(b"\x00\x01\x02" * 100)
    with pytest.raises(MotionFormatError):
        load_motion(amc, asf=amc)


def test_missing_file_and_unknown_extension(tmp_path):
    with pytest.raises(MotionFormatError, match="cannot read"):
        load_motion(tmp_path / "nope.bvh")
    (tmp_path / "x.c3d").write_text("x")
    with pytest.raises(MotionFormatError, match="unknown motion file type"):
        load_motion(tmp_path / "x.c3d")


def amc_copy(data_dir, tmp_path) -> tuple[os.PathLike, list[str]]:
    src = data_dir / SMALL_AMC
    shutil.copy(src.with_name("02.asf"), tmp_path / "02.asf")
    return tmp_path / "02_01.amc", src.read_text().splitlines()


def test_amc_bone_not_in_asf(data_dir, tmp_path):
    path, lines = amc_copy(data_dir, tmp_path)
    k = first_line_with(lines, "lhumerus")
    lines[k] = lines[k].replace("lhumerus", "lwing")
    path.write_text("\n".join(lines))
    with pytest.raises(MotionFormatError) as e:
        load_motion(path)
    check(path, e.value, k + 1, "lwing")


@pytest.mark.parametrize(
    "case", ["value count", "non-numeric", "NaN", "frame order", "bone before frame", "no frames"]
)
def test_malformed_amc(data_dir, tmp_path, case):
    path, lines = amc_copy(data_dir, tmp_path)
    k = first_line_with(lines, "rtibia")
    frame2 = next(i for i, ln in enumerate(lines) if ln.strip() == "2")
    first = next(i for i, ln in enumerate(lines) if ln.strip() == "1")
    line, word = k + 1, ""
    if case == "value count":
        lines[k] = lines[k] + " 1.0"
        word = "values"
    elif case == "non-numeric":
        lines[k] = "rtibia x1"
        word = "non-numeric"
    elif case == "NaN":
        lines[k] = "rtibia nan"
        word = "non-finite"
    elif case == "frame order":
        lines[frame2] = "5"
        line, word = frame2 + 1, "frame"
    elif case == "bone before frame":
        lines.insert(first, "root 0 0 0 0 0 0")
        line, word = first + 1, "before"
    else:
        lines = lines[:first]
        line, word = None, "no frames"
    path.write_text("\n".join(lines))
    with pytest.raises(MotionFormatError) as e:
        load_motion(path)
    assert str(path) in str(e.value) and word.lower() in str(e.value).lower(), str(e.value)
    if line is not None:
        assert e.value.line == line


@pytest.mark.parametrize(
    "case", ["no bonedata", "unknown parent", "bad dof", "no length", "dup bone"]
)
def test_malformed_asf(data_dir, tmp_path, case):
    path, _ = amc_copy(data_dir, tmp_path)
    shutil.copy(data_dir / SMALL_AMC, path)
    asf = (tmp_path / "02.asf").read_text().splitlines()
    if case == "no bonedata":
        asf = [ln for ln in asf if ":bonedata" not in ln]
    elif case == "unknown parent":
        k = first_line_with(asf, "lfemur ltibia")
        asf[k] = asf[k].replace("lfemur ltibia", "lthigh ltibia")
    elif case == "bad dof":
        k = first_line_with(asf, "dof rx ry rz")
        asf[k] = "    dof rx ry rq"
    elif case == "no length":
        k = first_line_with(asf, "length 2.")
        asf[k] = ""
    else:
        k = first_line_with(asf, "name rfemur")
        asf[k] = asf[k].replace("rfemur", "lfemur")
    (tmp_path / "02.asf").write_text("\n".join(asf))
    with pytest.raises(MotionFormatError) as e:
        load_motion(path)
    assert "02.asf" in str(e.value)


def test_fuzzed_files_never_crash_elsewhere(data_dir, tmp_path):
    """Random truncations and byte flips either load or raise MotionFormatError."""
    rng = np.random.default_rng(1)
    for src, name in [(data_dir / SMALL_BVH, "f.bvh"), (data_dir / SMALL_AMC, "02_01.amc")]:
        raw = src.read_bytes()
        shutil.copy((data_dir / SMALL_AMC).with_name("02.asf"), tmp_path / "02.asf")
        for trial in range(60):
            data = bytearray(raw[: rng.integers(1, len(raw))] if trial % 2 else raw)
            for _ in range(rng.integers(0, 4)):
                data[rng.integers(len(data))] = int(rng.choice(list(b"x.-e \n{}:9\t")))
            (tmp_path / name).write_bytes(bytes(data))
            try:
                load_motion(tmp_path / name)
            except MotionFormatError:
                pass


def test_lone_amc_suggests_giving_its_asf(data_dir, tmp_path):
    amc = tmp_path / "02_01.amc"
    shutil.copy(data_dir / SMALL_AMC, amc)
    with pytest.raises(MotionFormatError) as e:
        load_motion(amc)
    assert "no ASF skeleton found" in str(e.value) and "asf=" in str(e.value)
    load_motion(amc, asf=data_dir / SMALL_AMC.replace("02_01.amc", "02.asf"))  # given: loads
