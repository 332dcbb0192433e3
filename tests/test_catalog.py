"""Catalog reading, selection, summaries, resampling and T-pose frames on the real data."""

from __future__ import annotations

import numpy as np
import pytest

from motionprior.cli.data import main as data_main
from motionprior.data.catalog import Catalog, has_tpose_first_frame
from motionprior.data.io import load_motion


def test_catalog_matches_provenance_totals(data_dir):
    cat = Catalog.read(data_dir)
    assert len(cat) == 418
    totals = {
        "walking": (104, 33481),
        "jumping": (7, 7984),
        "punching": (4, 5432),
        "golf": (41, 12752),
        "other": (262, 59316),
    }
    for cat_name, (clips, frames) in totals.items():
        sel = cat.select(category=cat_name)
        assert (len(sel), sum(c.frames for c in sel)) == (clips, frames)


def test_select_by_category_skeleton_source(data_dir):
    cat = Catalog.read(data_dir)
    sel = cat.select(category=["walking", "jumping"], skeleton="cmu-asf")
    assert {c.category for c in sel} == {"walking", "jumping"}
    assert {c.skeleton for c in sel} == {"cmu-asf"}
    assert len(cat.select(source="assimp__assimp")) == 1
    first = sel.clips[0]
    assert first.key not in {c.key for c in sel.select(exclude=[first.key])}


def test_summary_table(data_dir):
    text = Catalog.read(data_dir).summary()
    assert "| walking | bandai-bvh | 79 | 17045 |" in text
    assert "| **all** | | 418 | 118965 |" in text


def test_bad_catalogs(tmp_path):
    (tmp_path / "catalog.csv").write_text("path,frames\nx.bvh,3\n")
    with pytest.raises(ValueError, match="missing columns"):
        Catalog.read(tmp_path)
    (tmp_path / "catalog.csv").write_text(
        "path,category,frames,fps,skeleton\nx.bvh,walking,lots,30,s\n"
    )
    with pytest.raises(ValueError, match=r"catalog.csv:2"):
        Catalog.read(tmp_path)
    with pytest.raises(FileNotFoundError, match="MOTIONPRIOR_DATA"):
        Catalog.read(tmp_path / "nowhere")


def test_tpose_first_frames_are_found_where_they_are(data_dir):
    cat = Catalog.read(data_dir)
    expect = {
        "Arcadia-Liu__Real-Motion-Capture-Data-to-Cartoon": True,  # cgspeed
        "dongran__motionAnalysisHHT": None,  # cgspeed jumps yes, retargeted golf no
        "TMoCo__InverseKinematics": False,
        "DeepMotionEditing__deep-motion-editing": False,
        "cyun9601__CMU-MOCAP-Data": False,
    }
    for source, want in expect.items():
        for c in cat.select(source=source):
            got = has_tpose_first_frame(
                load_motion(data_dir / c.path, asf=data_dir / c.asf if c.asf else None)
            )
            if want is None:
                assert got == (c.skeleton == "cmu-bvh-31"), c.path
            else:
                assert got == want, c.path
    assert has_tpose_first_frame(
        load_motion(data_dir / "facebookresearch__fairmotion/tests/data/01_01.bvh")
    )


def test_load_clip_resamples_and_retargets(data_dir):
    cat = Catalog.read(data_dir)
    bandai = cat.select(skeleton="bandai-bvh", category="walking").clips[0]
    m30 = cat.load(bandai, retarget=False)
    m120 = cat.load(bandai, fps=120)
    assert m120.fps == 120 and m120.skeleton.name == "canonical"
    assert (m120.num_frames - 1) / 120 == pytest.approx((m30.num_frames - 1) / 30)
    assert m120.num_frames == 4 * (m30.num_frames - 1) + 1
    cg = cat.select(source="Arcadia-Liu__Real-Motion-Capture-Data-to-Cartoon").clips[0]
    assert cat.load(cg).num_frames == cg.frames - 1  # T-pose dropped
    assert cat.load(cg, drop_tpose=False).num_frames == cg.frames


def test_resample_keeps_rotations_between_frames(data_dir):
    cat = Catalog.read(data_dir)
    clip = cat.select(skeleton="cmu-asf").clips[0]
    m = cat.load(clip, retarget=False).slice(0, 121)
    half = m.resample(60)
    assert half.num_frames == 61
    assert np.allclose(half.local_rotations, m.local_rotations[::2], atol=1e-9)
    assert np.allclose(half.root_positions, m.root_positions[::2], atol=1e-12)


def test_info_command(data_dir, capsys):
    assert data_main(["info", "--root", str(data_dir)]) == 0
    out = capsys.readouterr().out
    assert "418 clips" in out and "| golf | neuron-bvh-59 | 26 | 8265 |" in out
    assert data_main(["info", "--root", str(data_dir / "nowhere")]) == 2
    assert "MOTIONPRIOR_DATA" in capsys.readouterr().err
