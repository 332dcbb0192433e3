"""Files the project writes read back as what they are, and implausible input is refused.

- reconstruction_native.bvh is written in the input's own units: read back with its rig, it
  gives the reconstruction's positions in metres (not 5.6x too large, as when it was written
  in cm under a rig that says CMU units);
- the canonical reconstruction.bvh is a valid input (conf/rig/canonical.yaml) and reads back
  as the very motion that was written;
- a truncated C3D (a file ezc3d wrote, cut short) is an error, not a shorter take;
- a body 5 m tall, or a recording too short to calibrate on, is a clear error.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from motionprior.data import canonical
from motionprior.data.io import MotionFormatError, load_motion, save_bvh
from motionprior.data.io.c3d import read_c3d, write_c3d
from motionprior.data.io.recording import Recording, write_recording
from motionprior.data.paths import config_dir
from motionprior.errors import InputError
from motionprior.inputs import body_height, load_motion_file, load_recording
from motionprior.ops.so3 import rotation_angle
from motionprior.reconstruct import reconstruct as run
from motionprior.viz import joint_positions
from tests.samples import SMALL_BVH, quick_prior


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("runs")


def cfg_for(args: list[str]):
    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        return compose("reconstruct", overrides=args)


def test_native_and_canonical_outputs_read_back_as_inputs(data_dir, runs, tmp_path):
    native_in = data_dir / SMALL_BVH  # CMU 31-joint BVH: its rig reads CMU units (5.64 cm)
    out = tmp_path / "a"
    base = [*quick_prior(data_dir, runs, max_iter=5), "max_seconds=0.5"]
    summary = run(cfg_for([f"input={native_in}", f"out={out}", *base]))
    # the metric of every command: the 21 non-root canonical joints
    assert summary["metrics"]["joints"] == list(canonical.JOINTS[1:])

    rec = load_motion_file(out / "reconstruction.bvh", "reconstruction")  # canonical rig
    assert rec.tpose.rig.name == "canonical"
    native = load_motion_file(out / "reconstruction_native.bvh", "native")  # rig detected
    assert native.tpose.rig.name == "cmu-bvh-31"
    # the same motion in metres whichever file is read: the body is its own size
    assert 1.2 < body_height(native.canonical.skeleton) < 2.0
    diff = np.abs(joint_positions(native.canonical) - joint_positions(rec.canonical)).max()
    # (under a millimetre: the native file goes through the geometric retargeting's per-clip
    # mean frame offsets and back; a units mix-up would be centimetres to metres)
    assert diff < 1e-3, diff
    # the input's own bones, at its own scale: the native skeleton read back is the input's
    src = load_motion_file(native_in, "input")
    assert np.allclose(native.native.skeleton.offsets, src.native.skeleton.offsets, atol=1e-6)

    # the canonical BVH read back is the motion written (rotations to the file's precision)
    written = load_motion(out / "reconstruction.bvh")
    ang = rotation_angle(
        np.swapaxes(written.local_rotations, -1, -2) @ rec.canonical.local_rotations
    )
    assert np.degrees(ang).max() < 1e-3
    # ... and reconstructs as an input= motion of its own
    again = run(cfg_for([f"input={out / 'reconstruction.bvh'}", f"out={tmp_path / 'b'}", *base]))
    assert np.isfinite(again["metrics"]["err_deg"])
    assert json.loads((tmp_path / "b" / "metrics.json").read_text())["input"].endswith(
        "reconstruction.bvh"
    )


def test_a_truncated_c3d_is_an_error(tmp_path):
    rng = np.random.default_rng(0)
    rec = Recording(rng.normal(size=(100, 6, 3)), None, [f"m{i}" for i in range(6)], 100.0)
    full = write_c3d(rec, tmp_path / "full.c3d")  # ezc3d writes it
    assert read_c3d(full).positions.shape[0] == 100
    data = full.read_bytes()
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(MotionFormatError, match="truncated: its header declares 100 frames"):
        read_c3d(cut)
    with pytest.raises(InputError, match="cut.c3d"):
        load_recording(cut)  # what motionprior-reconstruct markers= reads it with


def test_a_body_5_m_tall_is_refused(data_dir, tmp_path):
    m = load_motion(data_dir / SMALL_BVH, units="cmu")
    # the subject made 5 m tall, as a file in the wrong units would be
    s = 5.0 / body_height(load_motion_file(data_dir / SMALL_BVH, "input").canonical.skeleton)
    giant = replace(
        m,
        skeleton=replace(
            m.skeleton,
            offsets=m.skeleton.offsets * s,
            end_sites={k: v * s for k, v in m.skeleton.end_sites.items()},
        ),
        root_positions=m.root_positions * s,
    )
    path = tmp_path / "giant.bvh"
    save_bvh(giant, path, units="cmu")
    with pytest.raises(InputError, match=r"giant.bvh: its body is 5\.00 m tall"):
        load_motion_file(path, "input")


def test_markers_of_a_giant_or_too_few_frames_are_refused(data_dir, runs, tmp_path):
    from motionprior.data.cache import load_canonical
    from motionprior.data.catalog import Catalog
    from motionprior.recon.markers import load_markerset, synthesize_markers
    from motionprior.recon.physical_markers import load_physical_markerset

    cat = Catalog.read(data_dir)
    walk = load_canonical(cat, cat.select(category="walking").clips[:1], 30, None, False)[0]
    pos, _ = synthesize_markers(walk.slice(0, 20), load_markerset("sparse6"))
    giant = tmp_path / "giant.csv"
    write_recording(Recording(pos * 3.4, None, load_markerset("sparse6").names, 30.0), giant)
    base = quick_prior(data_dir, runs, max_iter=5)
    with pytest.raises(InputError, match="markers .*giant.csv: the markers span a body"):
        run(cfg_for([f"markers={giant}", f"out={tmp_path / 'g'}", *base]))

    ps = load_physical_markerset("cmu41")
    skin, _ = synthesize_markers(walk.slice(0, 2), ps.as_markerset())
    short = write_c3d(Recording(skin, None, ps.labels, 30.0), tmp_path / "short.c3d")
    args = [f"markers={short}", "markerset=cmu41", f"out={tmp_path / 's'}", *base]
    with pytest.raises(InputError, match="short.c3d: 2 frame.*needs at least 3"):
        run(cfg_for(args))


def test_view_compares_an_amc_and_a_canonical_bvh_on_every_canonical_joint(
    data_dir, tmp_path, capsys
):
    """An ASF/AMC shares one joint name ('head') with the canonical body: the two are still
    both retargeted and compared on the 22 canonical joints, not on that one."""
    from motionprior.cli.view import main as view_main

    amc = data_dir / "cyun9601__CMU-MOCAP-Data/data/CMU/asfamc/subjects/02/02_01.amc"
    rec = tmp_path / "reconstruction.bvh"
    save_bvh(load_motion_file(amc, "input").canonical.slice(0, 30), rec)
    assert set(load_motion(amc).skeleton.joint_names) & set(canonical.JOINTS) == {"head"}
    argv = [str(amc), str(rec), "--out", str(tmp_path / "v.gif"), "--color-by-error"]
    assert view_main([*argv, "--seconds", "0.1"]) == 0, capsys.readouterr().err
    text = capsys.readouterr().out
    assert "both retargeted to the canonical body, compared on its 22 joints" in text
    assert "mean 0.00 cm over 22 joints" in text, text
