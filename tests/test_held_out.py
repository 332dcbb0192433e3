"""Holding out by take everywhere: the README's view example, `input=` matched to the catalog
by content as well as path, and `motionprior-fit exclude=`."""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from motionprior.data.catalog import Catalog
from motionprior.data.paths import config_dir
from motionprior.errors import InputError
from motionprior.features import PoseFeaturizer
from motionprior.inputs import held_out_keys, load_motion_file
from motionprior.reconstruct import training_clips

REPO = Path(__file__).resolve().parents[1]
AMC = "cyun9601__CMU-MOCAP-Data/data/CMU/asfamc/subjects/02/02_01"  # take cmu:02_01 ...
BVH = "TMoCo__InverseKinematics/bvh/02_01"  # ... which this file holds too


@pytest.fixture(scope="module")
def cat(data_dir) -> Catalog:
    return Catalog.read(data_dir)


def test_the_view_example_holds_out_the_take_not_the_file(cat):
    spec = importlib.util.spec_from_file_location("mve", REPO / "docs" / "make_view_example.py")
    mve = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mve)
    test, train = mve.held_out_split(cat.select(category="walking"))
    assert test.key == AMC
    keys = {c.key for c in train}
    assert BVH not in keys and AMC not in keys  # the twin file is not training the picture
    assert len(train) == len(cat.select(category="walking").clips) - 2


def test_held_out_keys_expands_takes_keys_paths_and_copies(cat, tmp_path):
    both = {AMC, BVH}
    assert held_out_keys(cat, ["cmu:02_01"]) == both  # a take id
    assert held_out_keys(cat, [BVH]) == both  # a clip key
    assert held_out_keys(cat, "cmu:02_01") == both  # one item, not its characters
    copy = tmp_path / "my_walk.bvh"  # a copy outside the data root: matched by its sha256
    shutil.copy(cat.root / f"{BVH}.bvh", copy)
    assert held_out_keys(cat, [str(copy)]) == both
    with pytest.raises(InputError, match="exclude: 'no-such-take' is no take"):
        held_out_keys(cat, ["no-such-take"])


def test_a_copied_catalog_file_is_held_out_of_its_own_prior(cat, tmp_path, data_dir):
    copy = tmp_path / "renamed.bvh"
    shutil.copy(cat.root / f"{BVH}.bvh", copy)
    loaded = load_motion_file(copy, "input", catalog=cat, fps=30)
    assert loaded.key == BVH  # found by content, not path
    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        cfg = compose(
            "reconstruct",
            overrides=[f"input={copy}", f"data.root={data_dir}", "data.db=self", "data=walking"],
        )
    train = {c.key for c in training_clips(cfg, cat, {loaded.key})}
    assert train and not train & {AMC, BVH}
    # an edited copy is another file: not matched (and not claimed to be held out)
    edited = tmp_path / "edited.bvh"
    edited.write_bytes(copy.read_bytes() + b"\n")
    assert load_motion_file(edited, "input", catalog=cat, fps=30).key is None


def test_fit_excludes_whole_takes(tmp_path, data_dir):
    from motionprior.fit import fit

    boxing = "assimp__assimp/test/models/BVH/Boxing_Toes"
    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        cfg = compose(
            "fit",
            overrides=[
                "preset=paper",  # the self database: the four punching clips
                "data=punching",
                "data.fps=30",
                f"data.root={data_dir}",
                "prior.n_components=2",
                "prior.latent_dim=2",
                "prior.max_iter=3",
                f"paths.runs={tmp_path}",
                f"out={tmp_path / 'prior'}",
                f"exclude=[cmu:02_05,{boxing}.bvh]",  # a take id and a catalog path
            ],
        )
    out = fit(cfg)
    meta = json.loads((out / "featurizer.json").read_text())
    assert len(meta["clips"]) == 2 and all("Bandai" in k for k in meta["clips"])
    assert set(meta["excluded"]) == {
        "cyun9601__CMU-MOCAP-Data/data/CMU/asfamc/subjects/02/02_05",
        boxing,
    }
    # the one pose layout: root tilt + 21 joints, whatever moves in the training clips
    assert PoseFeaturizer.from_state_dict(meta["featurizer"]).is_canonical
