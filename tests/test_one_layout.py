"""One pose layout and one metric in every command: the canonical layout (root tilt + 21
joints, fitted on no data) everywhere, the error over the 21 joints, and a prior file of an
older motionprior-fit (a layout fitted on its training clips) still loads and is scored the
same way."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

from hydra import compose, initialize_config_dir

from motionprior.data import canonical
from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog
from motionprior.data.paths import config_dir
from motionprior.evaluation.prior_cache import fit_or_load, training_windows
from motionprior.features import PoseFeaturizer
from motionprior.priors import build_prior
from motionprior.reconstruct import reconstruct as run
from tests.samples import SMALL_BVH


def test_the_canonical_layout_is_the_tables_and_depends_on_no_data():
    feat = PoseFeaturizer.canonical()
    assert feat.is_canonical and feat.dim == 3 * 22
    assert feat.moving == list(range(1, len(canonical.JOINTS)))
    assert not PoseFeaturizer(22, range(1, 21)).is_canonical


def test_a_catalog_prior_is_fitted_on_the_canonical_layout(data_dir, tmp_path):
    cat = Catalog.read(data_dir)
    clips = cat.select(category="punching", skeleton="bandai-bvh").clips

    def load(cl):
        return load_canonical(cat, cl, 30, tmp_path / "m", progress=False)

    cfg = {"name": "fa", "n_components": 2, "latent_dim": 2, "max_iter": 2}
    data = {"fps": 30, "window": 1, "stride": 2, "max_windows": None, "seed": 0}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prior, feat, _ = fit_or_load(cfg, clips, load, data, tmp_path / "p")
    assert feat.is_canonical and prior.n_features == 2 * feat.dim


def test_an_older_prior_file_with_a_fitted_layout_still_reconstructs(data_dir, tmp_path, capsys):
    cat = Catalog.read(data_dir)
    train = load_canonical(
        cat, cat.select(category="punching", skeleton="bandai-bvh").clips, 30, None, False
    )
    # what motionprior-fit wrote before: a layout of the joints that moved (toes left out)
    old = PoseFeaturizer(22, [j for j in range(1, 22) if j not in (4, 8)])
    X = training_windows(train, old, window=1, stride=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prior = build_prior("fa", n_components=2, latent_dim=2, max_iter=3).fit(X)
    saved = tmp_path / "old"
    saved.mkdir()
    prior.save(saved / "prior.pt")
    meta = {"featurizer": old.state_dict(), "window": 1, "data": {"fps": 30}}
    (saved / "featurizer.json").write_text(json.dumps(meta))
    args = [
        f"input={data_dir / SMALL_BVH}",
        f"prior_file={saved / 'prior.pt'}",
        f"data.root={data_dir}",
        f"out={tmp_path / 'out'}",
        "max_seconds=0.3",
        "progress=false",
    ]
    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        cfg = compose("reconstruct", overrides=args)
    summary = run(cfg)
    text = capsys.readouterr().out
    assert "the prior's pose layout has 19 of the 21 canonical joints" in text
    # scored as every command scores: over the 21 joints, not the prior's 19
    assert summary["metrics"]["joints"] == list(canonical.JOINTS[1:])
    assert "per joint (21 canonical joints)" in text
    assert Path(summary["outputs"]["native_bvh"]).is_file()
