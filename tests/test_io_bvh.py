"""BVH and ASF/AMC reading on the real catalog, BVH writing, and the format quirks readers meet."""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch

from motionprior.data.catalog import Catalog
from motionprior.data.io import load_motion, save_bvh
from motionprior.ops.kinematics import ForwardKinematics
from tests.samples import SMALL_AMC, SMALL_BVH, one_per_rig


def positions(m) -> np.ndarray:
    lt = None if m.local_translations is None else torch.as_tensor(m.local_translations)
    p, _ = ForwardKinematics(m.skeleton)(
        torch.as_tensor(m.root_positions), torch.as_tensor(m.local_rotations), lt
    )
    return p.numpy()


def load_clip_raw(root, clip):
    return load_motion(root / clip.path, asf=root / clip.asf if clip.asf else None)


def test_sample_of_every_rig_loads_with_catalog_frame_counts(data_dir):
    for clip in one_per_rig(data_dir):
        m = load_clip_raw(data_dir, clip)
        assert m.num_frames == clip.frames, clip.path
        assert m.fps == pytest.approx(clip.fps), clip.path
        assert np.isfinite(positions(m)).all()


@pytest.mark.slow
def test_every_catalog_clip_loads_with_catalog_frame_counts(data_dir):
    bad = []
    for clip in Catalog.read(data_dir):
        m = load_clip_raw(data_dir, clip)
        if m.num_frames != clip.frames or abs(m.fps - clip.fps) > 1e-6:
            bad.append((clip.path, m.num_frames, clip.frames, m.fps, clip.fps))
        assert np.isfinite(positions(m)).all(), clip.path
    assert not bad


def test_units_are_metres(data_dir):
    """Pelvis height of a standing adult is ~0.9-1.1 m in every rig (CMU units, cm, ...)."""
    for clip in one_per_rig(data_dir):
        m = load_clip_raw(data_dir, clip)
        p = positions(m)
        height = np.median(p[..., 1].max(axis=1) - p[..., 1].min(axis=1))
        assert 1.2 < height < 2.2, (clip.path, height)


def test_cmu_units_from_asf_length(data_dir):
    """CMU ASF `length 0.45`: one unit is 1/0.45 inch, so lfemur (7.15778 units) is 0.404 m."""
    m = load_motion(data_dir / SMALL_AMC)
    text = (data_dir / SMALL_AMC).with_name("02.asf").read_text()
    block = text[text.index("name lfemur") :]
    length = float(re.search(r"length\s+(\S+)", block).group(1))
    got = np.linalg.norm(m.skeleton.offsets[m.skeleton.index("ltibia")])
    assert got == pytest.approx(length * 0.0254 / 0.45, rel=1e-9)


@pytest.mark.parametrize("which", ["bvh", "amc", "bandai", "neuron"])
def test_save_bvh_round_trip_is_exact(data_dir, tmp_path, which):
    paths = {
        "bvh": SMALL_BVH,
        "amc": SMALL_AMC,
        "bandai": "BandaiNamcoResearchInc__Bandai-Namco-Research-Motiondataset/"
        "Bandai-Namco-Research-Motiondataset-1/data/dataset-1_bow_active_001.bvh",
        "neuron": "chudai8141__golf2/GolfMEMD/data/golf/0408/8Plane-nee_Take_001.bvh",
    }
    m = load_motion(data_dir / paths[which])
    out = tmp_path / "out.bvh"
    save_bvh(m, out)
    back = load_motion(out)
    assert back.num_frames == m.num_frames and back.fps == pytest.approx(m.fps)
    assert back.skeleton.joint_names == m.skeleton.joint_names
    assert np.abs(positions(back) - positions(m)).max() < 1e-6
    # the writer picks the unit; the reader's guess must come back to metres
    save_bvh(m, tmp_path / "m.bvh", units="m")
    assert np.abs(positions(load_motion(tmp_path / "m.bvh", units="m")) - positions(m)).max() < 1e-6


def test_any_rotation_channel_order(data_dir, tmp_path):
    """Each joint may list its rotation channels in any order (and positions anywhere)."""
    m = load_motion(data_dir / SMALL_BVH)
    orders = ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]
    rng = np.random.default_rng(0)
    chans = []
    for j, _ in enumerate(m.skeleton.joint_names):
        rot = [f"{a}rotation" for a in orders[rng.integers(6)]]
        chans.append(
            tuple(rot[:1] + ["Zposition", "Xposition", "Yposition"] + rot[1:])
            if j == 0
            else tuple(rot)
        )
    m.skeleton.channels = chans
    save_bvh(m, tmp_path / "orders.bvh")
    back = load_motion(tmp_path / "orders.bvh")
    assert back.skeleton.channels == chans
    assert np.abs(positions(back) - positions(m)).max() < 1e-6


def test_tabs_crlf_and_scientific_notation(data_dir, tmp_path):
    src = (data_dir / SMALL_BVH).read_text()
    head, motion = src.split("MOTION")
    lines = motion.strip().splitlines()
    values = [" ".join(f"{float(v):.12e}" for v in ln.split()) for ln in lines[2:]]
    text = (
        head.replace("    ", "\t").replace(" ", "\t") + "MOTION\n" + "\n".join(lines[:2] + values)
    )
    (tmp_path / "odd.bvh").write_bytes(text.replace("\n", "\r\n").encode())
    a, b = load_motion(data_dir / SMALL_BVH), load_motion(tmp_path / "odd.bvh")
    assert np.abs(positions(a) - positions(b)).max() < 1e-9


def test_end_sites_and_six_channel_joints(data_dir):
    bandai = load_motion(
        data_dir / "BandaiNamcoResearchInc__Bandai-Namco-Research-Motiondataset/"
        "Bandai-Namco-Research-Motiondataset-1/data/dataset-1_bow_active_001.bvh"
    )
    assert all(len(c) == 6 for c in bandai.skeleton.channels)
    assert bandai.local_translations is not None  # Hips moves under a static joint_Root
    hips = bandai.skeleton.index("Hips")
    assert np.ptp(bandai.local_translations[:, hips], axis=0).max() > 0.05
    cmu = load_motion(data_dir / SMALL_BVH)
    tips = {cmu.skeleton.joint_names[j] for j in cmu.skeleton.end_sites}
    assert tips == {
        "Head",
        "LeftToeBase",
        "RightToeBase",
        "LeftHandIndex1",
        "RightHandIndex1",
        "LThumb",
        "RThumb",
    }
