"""C3D and TRC marker files, physical marker sets and their clusters.

The TRC and C3D files here are written by hand (another tool's conventions: OpenSim's TRC
header, a C3D lab frame that is neither Y nor Z up) with known positions; the marker sets are
checked on a real clip's synthetic skin markers (exact, so cluster poses must be exact too).
"""

from __future__ import annotations

import numpy as np
import pytest

from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.io import MotionFormatError
from motionprior.data.io.c3d import lab_to_world, read_c3d, write_c3d
from motionprior.data.io.marker_files import read_marker_file
from motionprior.data.io.recording import Recording
from motionprior.data.io.trc import read_trc, write_trc
from motionprior.recon.markers import load_markerset, synthesize_markers
from motionprior.recon.physical_markers import (
    load_physical_markerset,
    physical_markerset_from_dict,
    rigid_fit,
)

# OpenSim's layout (as its examples and OpenCap write it): tabs, a blank line after the X/Y/Z
# row, an empty cell for a gap; Units mm; Y up
TRC = (
    "PathFileType\t4\t(X/Y/Z)\twalk.trc\n"
    "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
    "\tOrigNumFrames\n"
    "100.00\t100.00\t3\t2\tmm\t100.00\t1\t3\n"
    "Frame#\tTime\tLASI\t\t\tRASI\t\t\n"
    "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n"
    "\n"
    "1\t0.000\t100.0\t950.5\t20.0\t-120.0\t951.0\t22.0\n"
    "2\t0.010\t101.0\t951.5\t21.0\t\t\t\n"
    "3\t0.020\t102.0\t952.5\t22.0\t-118.0\t953.0\t24.0\n"
)


def test_trc_from_another_tool(tmp_path):
    path = tmp_path / "walk.trc"
    path.write_text(TRC)
    rec = read_trc(path)
    assert rec.names == ["LASI", "RASI"] and rec.fps == 100.0 and rec.rotations is None
    np.testing.assert_allclose(rec.positions[0], [[0.1, 0.9505, 0.02], [-0.12, 0.951, 0.022]])
    assert np.isnan(rec.positions[1, 1]).all() and np.isfinite(rec.positions[1, 0]).all()
    np.testing.assert_allclose(rec.positions[2, 1], [-0.118, 0.953, 0.024])
    # a Z-up TRC: Z becomes Y
    zup = read_trc(path, up="z")
    np.testing.assert_allclose(zup.positions[0, 0], [0.1, 0.02, -0.9505])
    # no Units in the header: the option's
    no_units = tmp_path / "nounits.trc"
    no_units.write_text(TRC.replace("\tUnits", "").replace("\tmm", ""))
    np.testing.assert_allclose(read_trc(no_units, units="m").positions[0, 0], [100, 950.5, 20])
    # and back: our writer, read again (and through the by-extension reader)
    out = write_trc(rec, tmp_path / "again.trc", units="cm")
    back = read_marker_file(out)
    np.testing.assert_allclose(back.positions, rec.positions, atol=1e-8)


def _c3d(path, points_mm, labels, x_screen=None, y_screen=None, units="mm"):
    """A C3D written with ezc3d directly: points (T, M, 3) in the lab frame."""
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [200.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    T, M = points_mm.shape[:2]
    pts = np.ones((4, M, T))
    pts[:3] = points_mm.transpose(2, 1, 0)
    c["data"]["points"] = pts
    if units:
        c.add_parameter("POINT", "UNITS", units)
    if x_screen:
        c.add_parameter("POINT", "X_SCREEN", x_screen)
        c.add_parameter("POINT", "Y_SCREEN", y_screen)
    c.write(str(path))
    return path


def test_c3d_axes_and_units_from_the_file(tmp_path):
    lab = np.array([[[1000.0, 2000.0, 3000.0], [10.0, 20.0, 30.0]]] * 2)
    lab[1, 1] = np.nan
    # a lab whose screen-right is +Y and screen-up +Z: world X = lab Y, Y = lab Z, Z = lab X
    path = _c3d(tmp_path / "yx.c3d", lab, ["A", "B"], "+Y", "+Z")
    rec = read_c3d(path, up="y")  # the file's parameters win over the option
    assert rec.names == ["A", "B"] and rec.fps == 200.0
    np.testing.assert_allclose(rec.positions[0], [[2.0, 3.0, 1.0], [0.02, 0.03, 0.01]], atol=1e-6)
    assert np.isnan(rec.positions[1, 1]).all()
    # metres in the file, Y up
    rec = read_c3d(_c3d(tmp_path / "m.c3d", lab / 1000, ["A", "B"], "+X", "+Y", units="m"))
    np.testing.assert_allclose(rec.positions[0, 0], [1.0, 2.0, 3.0], atol=1e-6)
    # no axes in the file: the option (default Z up)
    rec = read_c3d(_c3d(tmp_path / "noaxes.c3d", lab, ["A", "B"], units=None))
    np.testing.assert_allclose(rec.positions[0, 0], [1.0, 3.0, -2.0], atol=1e-6)
    np.testing.assert_allclose(lab_to_world("+X", "+Z") @ [1, 2, 3], [1, 3, -2])
    # a Vicon subject prefix is dropped
    rec = read_c3d(_c3d(tmp_path / "pre.c3d", lab, ["Bob:A", "Bob:B"], "+X", "+Z"))
    assert rec.names == ["A", "B"]


def test_c3d_round_trip_of_real_markers(data_dir, tmp_path):
    cat = Catalog.read(data_dir)
    clip = cat.select(category="walking", skeleton="cmu-asf").clips[0]
    motion = load_canonical(cat, [clip], 60, tmp_path / "m", progress=False)[0].slice(0, 40)
    ps = load_physical_markerset("cmu41")
    pos, _ = synthesize_markers(motion, ps.as_markerset())
    pos[5:9, 3] = np.nan
    rec = Recording(pos, None, ps.labels, 60.0)
    path = write_c3d(rec, tmp_path / "take.c3d")
    back = read_marker_file(path)
    assert back.names == ps.labels and back.fps == 60.0
    assert (np.isnan(back.positions) == np.isnan(pos)).all()
    ok = np.isfinite(pos)
    assert np.abs(back.positions[ok] - pos[ok]).max() < 1e-4  # float32 mm in the file


def test_malformed_files_give_one_line_errors(tmp_path):
    lab = np.ones((3, 2, 3))
    good = _c3d(tmp_path / "good.c3d", lab, ["A", "B"], "+X", "+Z")
    cases = {}
    trunc = tmp_path / "trunc.c3d"
    trunc.write_bytes(good.read_bytes()[:600])
    cases[trunc] = "not a readable C3D"
    text = tmp_path / "text.c3d"
    text.write_text("hello\n")
    cases[text] = "not a readable C3D"
    bad_units = _c3d(tmp_path / "inch.c3d", lab, ["A", "B"], "+X", "+Z", units="in")
    cases[bad_units] = "POINT:UNITS 'in'"
    bad_axes = _c3d(tmp_path / "axes.c3d", lab, ["A", "B"], "+Z", "-Z")
    cases[bad_axes] = "the same axis"
    for name, body, words in (
        ("cell.trc", TRC.replace("952.5", "9x2.5"), "'9x2.5' is not a number"),
        ("head.trc", TRC.replace("PathFileType", "Path"), "not a TRC file"),
        ("rate.trc", TRC.replace("100.00\t100.00\t3", "fast\t100.00\t3"), "DataRate"),
        ("count.trc", TRC.replace("\t3\t2\tmm", "\t3\t5\tmm"), "NumMarkers is 5"),
        ("empty.trc", "", "empty"),
    ):
        (tmp_path / name).write_text(body)
        cases[tmp_path / name] = words
    for path, words in cases.items():
        with pytest.raises(MotionFormatError) as info:
            read_marker_file(path)
        msg = str(info.value)
        assert words in msg and str(path) in msg and "\n" not in msg, msg
    with pytest.raises(ValueError, match="unknown marker file type"):
        read_marker_file(tmp_path / "take.mat")


def test_marker_set_configs():
    cmu, pig = load_physical_markerset("cmu41"), load_physical_markerset("plugin_gait")
    assert len(cmu) == 41 and len(pig) == 39
    assert {"LFHD", "RBHD", "C7", "RBAC", "LMT5", "RFIN"} <= set(cmu.labels)
    assert {"LASI", "RPSI", "LTIB", "RBAK"} <= set(pig.labels)
    for ps in (cmu, pig):
        names = {c.name for c in ps.clusters}
        assert {"head", "pelvis", "l_hand", "r_foot"} <= names
        assert set(ps.virtual["sparse6"]) == set(load_markerset("sparse6").names)
        norms = np.linalg.norm(ps.offsets, axis=1)
        assert norms.min() > 0.02  # skin markers sit off their joints
    with pytest.raises(ValueError, match="labels on several joints"):
        physical_markerset_from_dict(
            {
                "name": "bad",
                "markers": {
                    "A": {"joint": "head", "offset": [0.1, 0, 0]},
                    "B": {"joint": "head", "offset": [0, 0.1, 0]},
                    "C": {"joint": "neck", "offset": [0, 0, 0.1]},
                },
                "clusters": {"c": ["A", "B", "C"]},
            }
        )
    with pytest.raises(ValueError, match="unknown canonical joint 'skull'"):
        physical_markerset_from_dict({"name": "x", "markers": {"A": {"joint": "skull"}}})
    with pytest.raises(ValueError, match="physical marker set"):
        load_markerset("cmu41")


def test_cluster_pose_from_three_of_four_markers(data_dir, tmp_path):
    cat = Catalog.read(data_dir)
    clip = cat.select(category="walking", skeleton="bandai-bvh").clips[0]
    motion = load_canonical(cat, [clip], 30, tmp_path / "m", progress=False)[0].slice(0, 30)
    ps = load_physical_markerset("cmu41")
    pos, _ = synthesize_markers(motion, ps.as_markerset())
    vpos, vrot = synthesize_markers(motion, load_markerset("sparse6"))  # exact joint poses
    head = [ps.labels.index(n) for n in ("LFHD", "RFHD", "LBHD", "RBHD")]
    pos[:, head[1]] = np.nan  # RFHD occluded throughout: 3 of 4 seen
    pos[10:, head[2]] = np.nan  # from frame 10 only 2 of 4
    t, R = rigid_fit(ps.offsets[head], pos[:, head])
    assert np.abs(t[:10] - vpos[:10, 0]).max() < 1e-9
    assert np.abs(R[:10] - vrot[:10, 0]).max() < 1e-9
    assert np.isnan(t[10:]).all() and np.isnan(R[10:]).all()
    # the whole virtual sparse6 recording from the physical one
    rec, notes = ps.match(Recording(pos, None, ps.labels, 30.0))
    assert notes == []
    virt = ps.virtual_recording(rec, "sparse6")
    assert virt.names == load_markerset("sparse6").names
    ok = np.isfinite(virt.positions).all(-1)
    assert ok[:, 1:].all() and ok[:10, 0].all() and not ok[10:, 0].any()
    assert np.abs(virt.positions[ok] - vpos[ok]).max() < 1e-9
    assert np.abs(virt.rotations[ok] - vrot[ok]).max() < 1e-9


def test_unknown_labels_noted_missing_labels_refused():
    ps = load_physical_markerset("cmu41")
    T = 4
    names = ps.labels + ["*12", "LKNE_med"]
    rec = Recording(np.zeros((T, len(names), 3)), None, names, 100.0)
    got, notes = ps.match(rec, "take.c3d")
    assert got.names == ps.labels and len(notes) == 1 and "*12" in notes[0]
    short = Recording(np.zeros((T, 40, 3)), None, ps.labels[1:], 100.0)
    with pytest.raises(ValueError) as info:
        ps.match(short, "take.c3d")
    assert "take.c3d: lacks marker(s) ['LFHD']" in str(info.value)
    assert "\n" not in str(info.value)


def test_c3d_negative_residual_is_a_gap(tmp_path):
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = ("A", "B")
    pts = np.ones((4, 2, 3))
    pts[:3] = 100.0
    c["data"]["points"] = pts
    residuals = np.array([[[0.5, -1.0, 0.5], [0.5, 0.5, 0.5]]])  # A invalid in frame 1
    c["data"]["meta_points"] = {
        "residuals": residuals,
        "camera_masks": np.zeros((7, 2, 3), dtype=bool),
    }
    c.write(str(tmp_path / "res.c3d"))
    rec = read_c3d(tmp_path / "res.c3d")
    assert rec.missing().tolist() == [[False, False], [True, False], [False, False]]
    np.testing.assert_allclose(rec.positions[0, 0], [0.1, 0.1, -0.1])
