"""Marker recordings: CSV and NPZ round trips, units, the documented example, and clear errors
for every kind of malformed input."""

from __future__ import annotations

import re
import zipfile

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import motionprior.data.io.recording as recording
from motionprior.data.io.recording import Recording, read_recording, write_recording

NAMES = ["head", "pelvis", "l_wrist", "r_wrist"]


def sample(T: int = 25, orientations: bool = True, seed: int = 0) -> Recording:
    """A recording with NaN samples: whole markers missing for stretches, and single samples."""
    rng = np.random.default_rng(seed)
    M = len(NAMES)
    pos = rng.normal(scale=0.5, size=(T, M, 3)) + [0.0, 1.0, 0.0]
    rot = Rotation.random(T * M, random_state=seed).as_matrix().reshape(T, M, 3, 3)
    miss = rng.random((T, M)) < 0.15
    miss[5:12, 2] = True
    pos[miss] = np.nan
    rot[miss] = np.nan
    rot[3, 0] = np.nan  # an orientation missing while the position is there
    return Recording(pos, rot if orientations else None, NAMES, 120.0)


def assert_same(a: Recording, b: Recording, atol: float) -> None:
    assert a.names == b.names and a.fps == b.fps
    assert np.array_equal(np.isnan(a.positions), np.isnan(b.positions))
    np.testing.assert_allclose(a.positions, b.positions, atol=atol, equal_nan=True)
    assert (a.rotations is None) == (b.rotations is None)
    if a.rotations is not None:
        assert np.array_equal(np.isnan(a.rotations), np.isnan(b.rotations))
        np.testing.assert_allclose(a.rotations, b.rotations, atol=atol, equal_nan=True)


@pytest.mark.parametrize("ext", ["csv", "npz"])
@pytest.mark.parametrize("orientations", [True, False])
def test_round_trip(tmp_path, ext, orientations):
    rec = sample(orientations=orientations)
    path = write_recording(rec, tmp_path / f"take.{ext}")
    back = read_recording(path)
    assert_same(rec, back, atol=1e-8 if ext == "csv" else 1e-12)
    assert back.missing().sum() == rec.missing().sum() > 0
    assert [p.name for p in tmp_path.iterdir()] == [f"take.{ext}"]  # no temporary left behind


@pytest.mark.parametrize("ext", ["csv", "npz"])
@pytest.mark.parametrize("units,scale", [("cm", 100.0), ("mm", 1000.0), ("m", 1.0)])
def test_units_are_converted_to_metres(tmp_path, ext, units, scale):
    rec = sample(orientations=False)
    path = write_recording(rec, tmp_path / f"take.{ext}", units=units)
    if ext == "csv":
        lines = path.read_text().splitlines()
        assert lines[0] == f"# motionprior markers v1 fps=120 units={units}"
        first = next(i for i in range(len(NAMES)) if np.isfinite(rec.positions[0, i]).all())
        cells = lines[2].split(",")
        assert float(cells[2 + 3 * first]) == pytest.approx(rec.positions[0, first, 0] * scale)
    else:
        with np.load(path) as z:
            assert str(z["units"]) == units
            np.testing.assert_allclose(z["positions"], rec.positions * scale, equal_nan=True)
    assert_same(rec, read_recording(path), atol=1e-8)


def test_hand_written_csv_in_millimetres(tmp_path):
    path = tmp_path / "mm.csv"
    path.write_text(
        "# motionprior markers v1 fps=60 units=mm\n"
        "frame,time,head.px,head.py,head.pz,head.qw,head.qx,head.qy,head.qz\n"
        "# a comment line, and a blank line below\n"
        "\n"
        "10,0.1667,12.5,1650,-3,0.70710678,0,0.70710678,0\n"
        "11,0.1833,,,,NaN,nan,NAN,nan\n"
        "12,0.2, 13.0 ,1651.5,-2,1,0,0,0\n"
    )
    rec = read_recording(path)
    assert rec.fps == 60 and rec.names == ["head"] and rec.num_frames == 3
    np.testing.assert_allclose(rec.positions[0, 0], [0.0125, 1.65, -0.003])
    np.testing.assert_allclose(rec.positions[2, 0], [0.013, 1.6515, -0.002])
    assert np.isnan(rec.positions[1]).all() and np.isnan(rec.rotations[1]).all()
    # w, x, y, z: 90 degrees about +Y
    want = Rotation.from_rotvec([0, np.pi / 2, 0]).as_matrix()
    np.testing.assert_allclose(rec.rotations[0, 0], want, atol=1e-8)
    np.testing.assert_allclose(rec.rotations[2, 0], np.eye(3))


def test_quaternions_are_scalar_first(tmp_path):
    rot = Rotation.from_rotvec([[0.0, 0.0, np.pi / 2]]).as_matrix()[None]  # (1, 1, 3, 3)
    path = write_recording(Recording(np.zeros((1, 1, 3)), rot, ["m"], 30), tmp_path / "q.csv")
    cells = [float(c) for c in path.read_text().splitlines()[2].split(",")[5:]]
    np.testing.assert_allclose(cells, [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-8)


def test_the_documented_example_reads(tmp_path):
    """The CSV example of the module docstring is a valid file with what it says."""
    doc = recording.__doc__
    block = doc.split("version 1::\n\n")[1].split("\n\n")[0]
    path = tmp_path / "doc.csv"
    path.write_text("\n".join(line[4:] for line in block.splitlines()) + "\n")
    rec = read_recording(path)
    assert rec.names == ["head", "pelvis"] and rec.fps == 120 and rec.rotations is None
    assert rec.missing().tolist() == [[False, False], [False, True], [True, False]]


# -- malformed input -----------------------------------------------------------------------

HEADER = "# motionprior markers v1 fps=30 units=m"
COLS = "frame,time,a.px,a.py,a.pz,b.px,b.py,b.pz"
QCOLS = "frame,time,a.px,a.py,a.pz,a.qw,a.qx,a.qy,a.qz"

CSV_CASES = {
    "bad magic": ("# some markers fps=30 units=m\n" + COLS + "\n0,0,1,2,3,4,5,6\n", 1, "line 1"),
    "no header": (COLS + "\n0,0,1,2,3,4,5,6\n", 1, "must start with"),
    "no fps": ("# motionprior markers v1 units=m\n" + COLS + "\n", 1, "lacks fps"),
    "bad fps": ("# motionprior markers v1 fps=-3 units=m\n" + COLS + "\n", 1, "fps"),
    "unknown units": ("# motionprior markers v1 fps=30 units=inch\n" + COLS + "\n", 1, "inch"),
    "unknown field": ("# motionprior markers v1 fps=30 units=m up=z\n" + COLS + "\n", 1, "up"),
    "not key=value": ("# motionprior markers v1 fps=30 units=m v2\n" + COLS + "\n", 1, "v2"),
    "first columns": (HEADER + "\ntime,frame,a.px,a.py,a.pz\n0,0,1,2,3\n", 2, "frame,time"),
    "column order": (
        HEADER + "\nframe,time,a.px,a.pz,a.py\n0,0,1,2,3\n",
        2,
        "column 4 ('a.pz'): expected 'a.py'",
    ),
    "renamed column": (  # the column named is the wrong one, not the marker's first
        HEADER + "\nframe,time,a.px,a.pyy,a.pz\n0,0,1,2,3\n",
        2,
        "column 4 ('a.pyy'): expected 'a.py'",
    ),
    "mixed quaternions": (
        HEADER + "\nframe,time,a.px,a.py,a.pz,a.qw,a.qx,a.qy,a.qz,b.px,b.py,b.pz\n",
        2,
        "column 10",
    ),
    "duplicate marker": (HEADER + "\nframe,time,a.px,a.py,a.pz,a.px,a.py,a.pz\n", 2, "twice"),
    "no frames": (HEADER + "\n" + COLS + "\n", None, "no frames"),
    "too few cells": (HEADER + "\n" + COLS + "\n0,0,1,2,3,4,5,6\n1,0.03,1,2,3,4,5\n", 4, "7 cells"),
    "too many cells": (HEADER + "\n" + COLS + "\n0,0,1,2,3,4,5,6,7\n", 3, "9 cells"),
    "non-numeric": (HEADER + "\n" + COLS + "\n0,0,1,2,3,4,5,6\n1,0.03,1,2,3,4,five,6\n", 4, "b.py"),
    "infinite": (HEADER + "\n" + COLS + "\n0,0,1,inf,3,4,5,6\n", 3, "a.py"),
    "partial position": (HEADER + "\n" + COLS + "\n0,0,1,,3,4,5,6\n", 3, "partly missing"),
    "frame gap": (HEADER + "\n" + COLS + "\n0,0,1,2,3,4,5,6\n2,0.06,1,2,3,4,5,6\n", 4, "follows"),
    "fractional frame": (HEADER + "\n" + COLS + "\n0.5,0,1,2,3,4,5,6\n", 3, "integer"),
    "non-unit quaternion": (HEADER + "\n" + QCOLS + "\n0,0,1,2,3,.5,.5,.5,.2\n", 3, "columns 6-9"),
    "partial quaternion": (HEADER + "\n" + QCOLS + "\n0,0,1,2,3,1,0,,0\n", 3, "a.qy"),
    "empty file": ("", 1, "empty"),
}


@pytest.mark.parametrize("case", sorted(CSV_CASES))
def test_malformed_csv_names_file_and_line(tmp_path, case):
    text, line, words = CSV_CASES[case]
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError) as info:
        read_recording(path)
    msg = str(info.value)
    assert type(info.value) is ValueError, type(info.value)  # ours, not numpy's or csv's
    assert str(path) in msg and words in msg, msg
    if line is not None:
        assert f"{path}:{line}:" in msg, msg
    assert "\n" not in msg


def test_binary_csv_is_refused(tmp_path):
    path = tmp_path / "bin.csv"
    path.write_bytes(b"\x89PNG\x00\x00\xff\xfe")
    with pytest.raises(ValueError, match=re.escape(str(path))):
        read_recording(path)


def npz_arrays(**over) -> dict:
    T, M = 4, 2
    arrays = {
        "positions": np.zeros((T, M, 3)),
        "names": np.array(["a", "b"]),
        "fps": np.array(30.0),
        "units": np.array("m"),
    }
    arrays.update(over)
    return {k: v for k, v in arrays.items() if v is not None}


NPZ_CASES = {
    "no positions": (npz_arrays(positions=None), "'positions'"),
    "no units": (npz_arrays(units=None), "'units'"),
    "positions shape": (npz_arrays(positions=np.zeros((4, 2, 2))), "(T, M, 3)"),
    "names count": (npz_arrays(names=np.array(["a"])), "'names'"),
    "duplicate names": (npz_arrays(names=np.array(["a", "a"])), "duplicate"),
    "text positions": (npz_arrays(positions=np.full((4, 2, 3), "x")), "numbers"),
    "bad fps": (npz_arrays(fps=np.array(0.0)), "'fps'"),
    "fps text": (npz_arrays(fps=np.array("fast")), "'fps'"),
    "unknown units": (npz_arrays(units=np.array("ft")), "'ft'"),
    "unknown array": (npz_arrays(extra=np.zeros(3)), "unknown array"),
    "infinite": (npz_arrays(positions=np.full((4, 2, 3), np.inf)), "[0, 0]"),
    "partial nan": (
        npz_arrays(positions=np.array([[[0, np.nan, 0], [0, 0, 0]]] * 4)),
        "'positions'[0, 0]",
    ),
    "quaternion shape": (npz_arrays(quaternions=np.zeros((4, 2, 3))), "'quaternions'"),
    "non-unit quaternion": (
        npz_arrays(quaternions=np.tile([1.0, 0, 0, 0], (4, 2, 1)) * [[[1]], [[1]], [[2]], [[1]]]),
        "'quaternions'[2, 0]",
    ),
    "wrong format": (npz_arrays(format=np.array("other v9")), "'format'"),
}


@pytest.mark.parametrize("case", sorted(NPZ_CASES))
def test_malformed_npz_names_file_and_array(tmp_path, case):
    arrays, words = NPZ_CASES[case]
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    with pytest.raises(ValueError) as info:
        read_recording(path)
    msg = str(info.value)
    assert type(info.value) is ValueError
    assert str(path) in msg and words in msg, msg


def test_npz_with_pickled_names_or_not_a_zip(tmp_path):
    path = tmp_path / "obj.npz"
    np.savez(path, **npz_arrays(names=np.array(["a", "b"], dtype=object)))
    with pytest.raises(ValueError, match="object arrays"):
        read_recording(path)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file at all")
    with pytest.raises(ValueError, match="not a readable NPZ"):
        read_recording(junk)
    broken = tmp_path / "broken.npz"
    with zipfile.ZipFile(broken, "w") as z:
        z.writestr("positions.npy", b"\x93NUMPY garbage")
    with pytest.raises(ValueError, match=re.escape(str(broken))):
        read_recording(broken)


def test_missing_file_and_unknown_type(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such recording"):
        read_recording(tmp_path / "nope.csv")
    with pytest.raises(ValueError, match="expected .csv or .npz"):
        read_recording(tmp_path / "take.trc")
    with pytest.raises(ValueError, match="expected .csv or .npz"):
        write_recording(sample(), tmp_path / "take.c3d")
    with pytest.raises(ValueError, match="units"):
        write_recording(sample(), tmp_path / "take.csv", units="inch")


def test_recording_checks_its_arrays_and_selects_markers():
    with pytest.raises(ValueError, match="names"):
        Recording(np.zeros((3, 2, 3)), None, ["a"], 30)
    with pytest.raises(ValueError, match="rotations"):
        Recording(np.zeros((3, 2, 3)), np.zeros((3, 2, 4)), ["a", "b"], 30)
    with pytest.raises(ValueError, match="fps"):
        Recording(np.zeros((3, 2, 3)), None, ["a", "b"], 0)
    rec = sample()
    sub = rec.select(["r_wrist", "head"])
    np.testing.assert_array_equal(sub.positions, rec.positions[:, [3, 0]])
    with pytest.raises(KeyError, match="nose"):
        rec.select(["nose"])
