"""motionprior-reconstruct on a C3D of physical (skin) markers: no skeleton=, the subject
calibrated on the first frames; and the virtual sparse6 set derived from the clusters.

The C3D is synthetic (ground truth needed): a real held-out Bandai walk's cmu41 skin markers,
with 1.5 mm noise and bursts of missing samples, written Z up in mm by `write_c3d`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.io.c3d import write_c3d
from motionprior.data.io.recording import Recording
from motionprior.data.paths import config_dir
from motionprior.errors import InputError
from motionprior.evaluation.corruption import burst_mask
from motionprior.recon.markers import synthesize_markers
from motionprior.recon.physical_markers import load_physical_markerset
from motionprior.reconstruct import reconstruct as run
from tests.samples import quick_prior

HELD_OUT = (
    "BandaiNamcoResearchInc__Bandai-Namco-Research-Motiondataset/"
    "Bandai-Namco-Research-Motiondataset-1/data/dataset-1_walk_normal_001"
)


def overrides(data_dir: Path, runs: Path, tmp: Path) -> list[str]:
    """A quick prior (FA, K=4, d=2, eight Bandai walks at 30 Hz), gn solver."""
    return [
        *quick_prior(data_dir, runs, latent_dim=2, max_iter=20),
        "recon=gn",
        f"out={tmp / 'out'}",
        "calibration_frames=30",
        "calibration_rounds=2",
    ]


@pytest.fixture(scope="module")
def take(data_dir, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("take")
    cat = Catalog.read(data_dir)
    clip = next(c for c in cat.clips if c.key == HELD_OUT)
    motion = load_canonical(cat, [clip], 30, tmp / "m", progress=False)[0].slice(0, 45)
    ps = load_physical_markerset("cmu41")
    pos, _ = synthesize_markers(motion, ps.as_markerset())
    rng = np.random.default_rng(0)
    pos += rng.normal(0, 0.0015, pos.shape)
    pos[burst_mask(45, len(ps), 0.1, 6, rng)] = np.nan
    # an extra label the set does not know (a calibration wand)
    pos = np.concatenate([pos, pos[:, :1] + 0.5], axis=1)
    path = write_c3d(Recording(pos, None, ps.labels + ["WAND1"], 30.0), tmp / "take.c3d")
    return path, data_dir / clip.path, tmp


def cfg_for(args: list[str]):
    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        return compose("reconstruct", overrides=args)


def test_c3d_take_with_calibration_and_no_skeleton(data_dir, take, tmp_path, capsys):
    path, ref, tmp = take
    base = overrides(data_dir, tmp / "runs", tmp_path)
    out = run(cfg_for([f"markers={path}", "markerset=cmu41", f"reference={ref}", *base]))
    text = capsys.readouterr().out
    assert "ignoring 1 label(s) not in cmu41: WAND1" in text
    assert "calibrated on 30 frames" in text
    m = out["metrics"]
    assert np.isfinite(m["err_deg"]) and m["markerset"] == "cmu41"
    # skin markers (41, positions) against a tiny prior: a sane reconstruction
    assert m["err_deg"] < 20 and m["root_cm"] < 10, m
    assert json.loads(Path(out["outputs"]["metrics"]).read_text())["err_deg"] == m["err_deg"]
    # the calibration is in the run directory: bone lengths, each label's offset, residuals
    cal = json.loads(Path(out["outputs"]["calibration"]).read_text())
    assert cal["converged"] and cal["rms_mm"][-1] < cal["rms_mm"][0]
    assert len(cal["offsets_m"]) == 41 and "WAND1" not in cal["offsets_m"]
    assert 0.3 < cal["bone_lengths_m"]["l_knee"] < 0.6  # a thigh
    # the virtual sparse6 set from the clusters, same take
    out6 = run(
        cfg_for(
            [f"markers={path}", "markerset=cmu41", "virtual=sparse6", f"reference={ref}"] + base
        )
    )
    assert out6["metrics"]["markerset"] == "sparse6" and out6["metrics"]["orientations"]
    assert out6["metrics"]["err_deg"] < 25, out6["metrics"]


def test_physical_errors(data_dir, take, tmp_path):
    path, _, tmp = take
    base = overrides(data_dir, tmp / "runs", tmp_path)
    cases = {
        "lacks": ([f"markers={path}", "markerset=plugin_gait"], "lacks marker(s) ['LASI'"),
        "virtual": ([f"markers={path}", "markerset=sparse6", "virtual=sparse6"], "physical"),
        "no set": ([f"markers={path}", "markerset=cmu41", "virtual=full18"], "no virtual set"),
    }
    for name, (args, words) in cases.items():
        with pytest.raises(InputError) as info:
            run(cfg_for([*args, *base]))
        assert words in str(info.value) and "\n" not in str(info.value), (name, info.value)
