"""The recommended configuration (conf/preset/recommended.yaml) is what motionprior-reconstruct
and motionprior-fit use with no option; the evaluation (make table2/table3) keeps the paper's
K=50, d=5 and its prior cache keys; the preset's training-window options do what they say."""

from __future__ import annotations

import pytest
import torch
import yaml
from hydra import compose, initialize_config_dir

from motionprior.data import canonical
from motionprior.data.catalog import Catalog
from motionprior.data.paths import config_dir
from motionprior.evaluation.job import data_config
from motionprior.evaluation.prior_cache import clip_strides, training_windows, window_options
from motionprior.features import PoseFeaturizer, mirror_poses


def composed(name: str, overrides: list[str] | None = None):
    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        return compose(name, overrides=overrides or [])


def preset() -> dict:
    return yaml.safe_load((config_dir() / "preset" / "recommended.yaml").read_text())


@pytest.mark.parametrize("name", ["reconstruct", "fit"])
def test_recommended_is_the_default_of_reconstruct_and_fit(name):
    cfg = composed(name)
    for group, values in preset().items():
        for key, value in values.items():
            assert cfg[group][key] == value, (name, group, key)
    paper = composed(name, ["preset=paper"])
    assert (paper.prior.n_components, paper.prior.latent_dim) == (50, 5)
    assert paper.data.db == "self" and not paper.data.get("mirror")


def test_the_evaluation_keeps_the_paper_configuration():
    """make table3's jobs: K=50, d=5, and a data_cfg without the preset's keys (so the paper
    sweep's cached priors keep their keys); +preset=recommended turns them on."""
    cfg = composed("config", ["experiment=paper"])
    assert (cfg.prior.n_components, cfg.prior.latent_dim) == (50, 5)
    assert set(data_config(cfg)) == {"fps", "window", "stride", "max_windows", "seed"}
    rec = composed("config", ["+preset=recommended", "data=golf"])
    for key, value in preset().get("prior", {}).items():
        assert rec.prior[key] == value, key
    assert rec.data.category == "golf" and rec.data.db == preset()["data"]["db"]
    assert data_config(rec) == {**data_config(cfg), **window_options(rec.data)}


def test_window_options_mirror_and_focus(data_dir):
    """Mirroring doubles the windows with the mirror images; a focus stride takes more windows
    of the focus category's clips only."""
    cat = Catalog.read(data_dir)
    clips = cat.select(category="punching").clips[:1] + cat.select(category="other").clips[:1]
    motions = [cat.load(c, fps=30).slice(0, 90) for c in clips]
    f = PoseFeaturizer.full(len(canonical.JOINTS))
    plain = training_windows(motions, f, 1, 4)
    both = training_windows(motions, f, 1, 4, mirror=True)
    assert both.shape[0] == 2 * plain.shape[0]
    first = plain[: len(range(0, 89, 4))]
    d = f.dim
    mirrored = both[first.shape[0] : 2 * first.shape[0]]
    assert torch.allclose(mirrored[:, :d], mirror_poses(first[:, :d], f))
    opts = window_options({"category": "punching", "train_stride": 4, "focus_stride": 1})
    assert opts == {"focus": "punching", "focus_stride": 1}
    strides = clip_strides(clips, {"stride": 4, **opts})
    assert strides == [1, 4]
    weighted = training_windows(motions, f, 1, strides)
    assert weighted.shape[0] == 89 + len(range(0, 89, 4))
    assert window_options({"category": "golf", "train_stride": 4}) == {}
