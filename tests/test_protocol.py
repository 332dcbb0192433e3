"""The evaluation protocol on the real catalog: folds hold out whole takes (or sources), the
twins of a CMU trial always fall together, splits.json and dry runs, one joint set."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from motionprior.data import canonical
from motionprior.data.catalog import Catalog
from motionprior.evaluation.metrics import jerk, sequence_errors
from motionprior.evaluation.protocol import (
    PAPER_CATEGORIES,
    TooFewTrainingTakes,
    group_ids,
    make_splits,
)

PROTOCOLS = [("take", 5), ("take", "loo"), ("source", "loo"), ("source", 5)]


@pytest.fixture(scope="module")
def catalog(data_dir):
    return Catalog.read(data_dir)


def test_the_catalog_has_the_twin_takes(catalog):
    takes: dict[str, list[str]] = {}
    for c in catalog.clips:
        takes.setdefault(c.take_id, []).append(c.key)
    twins = {t: keys for t, keys in takes.items() if len(keys) > 1}
    assert set(twins) == {"cmu:01_01", "cmu:02_01"}
    assert all(len(k) == 2 for k in twins.values())


@pytest.mark.parametrize("group,folds", PROTOCOLS)
@pytest.mark.parametrize("db", ["self", "whole"])
@pytest.mark.parametrize("max_test", [None, 12])
def test_no_take_is_on_both_sides_of_a_fold(catalog, group, folds, db, max_test):
    gid = group_ids(catalog, group)
    take_of = {c.key: c.take_id for c in catalog.clips}
    fold_of_test: dict[str, int] = {}
    for cat in PAPER_CATEGORIES:
        try:
            splits = make_splits(catalog, cat, db, folds, max_test, 0, group)
        except TooFewTrainingTakes:
            assert group == "source" and db == "self"  # only where a category is one source
            continue
        tested = [c.key for s in splits for c in s.test]
        assert len(tested) == len(set(tested))  # every test clip in exactly one fold
        for s in splits:
            test_takes = {c.take_id for c in s.test}
            train_takes = {c.take_id for c in s.train}
            assert not test_takes & train_takes, (cat, s.fold)
            assert s.train and all(c.category == cat for c in s.train) or db == "whole"
            if group == "source":  # nothing of a held-out source group trains the prior
                assert not {gid[c.key] for c in s.test} & {gid[c.key] for c in s.train}
            for c in s.test:
                fold_of_test[c.key] = s.fold
    # the two files of a take are tested in the same fold (when both are test clips), and a
    # test clip's twin is never among its fold's training clips (checked above by take)
    by_take: dict[str, set[int]] = {}
    for key, f in fold_of_test.items():
        by_take.setdefault(take_of[key], set()).add(f)
    assert all(len(f) == 1 for f in by_take.values())


def test_twins_are_tested_together_and_never_train_each_other(catalog):
    for folds in (5, "loo"):
        for db in ("self", "whole"):
            splits = make_splits(catalog, "jumping", db, folds)  # every jumping clip is a test
            twin = [s for s in splits if any(c.take_id == "cmu:01_01" for c in s.test)]
            assert len(twin) == 1 and sum(c.take_id == "cmu:01_01" for c in twin[0].test) == 2
            walking = make_splits(catalog, "walking", db, folds)
            for s in walking:
                if any(c.take_id == "cmu:02_01" for c in s.test):
                    assert all(c.take_id != "cmu:02_01" for c in s.train)


def test_source_groups_merge_sources_that_share_a_take(catalog):
    gid = group_ids(catalog, "source")
    by_source = {c.source: gid[c.key] for c in catalog.clips}
    # 01_01 is in fairmotion and cyun9601, 02_01 in cyun9601 and TMoCo: one group
    assert (
        by_source["facebookresearch__fairmotion"]
        == by_source["cyun9601__CMU-MOCAP-Data"]
        == by_source["TMoCo__InverseKinematics"]
    )
    assert by_source["chudai8141__golf2"] != by_source["cyun9601__CMU-MOCAP-Data"]


def test_a_category_of_one_source_has_no_self_database_under_the_source_protocol(catalog):
    with pytest.raises(TooFewTrainingTakes, match="golf/self"):
        make_splits(catalog, "golf", "self", "loo", 12, 0, "source")
    assert make_splits(catalog, "golf", "whole", "loo", 12, 0, "source")  # whole db still runs


def test_bad_protocol_options_are_refused(catalog):
    with pytest.raises(ValueError, match="eval.group"):
        make_splits(catalog, "golf", "self", 5, group="clip")
    with pytest.raises(ValueError, match="eval.folds"):
        make_splits(catalog, "golf", "self", 0)
    with pytest.raises(ValueError, match="data.db"):
        make_splits(catalog, "golf", "everything", 5)


def test_dry_run_writes_splits_for_the_whole_paper_grid_without_loading(tmp_path, data_dir):
    runs = tmp_path / "runs"
    cmd = [
        sys.executable,
        "-m",
        "motionprior.cli.evaluate",
        "experiment=paper",
        "eval.dry_run=true",
        "eval.progress=false",
        f"paths.runs={runs}",
        f"hydra.sweep.dir={runs / 'paper'}",
    ]
    subprocess.run(cmd, check=True, capture_output=True)
    splits = sorted((runs / "paper").rglob("splits.json"))
    assert len(splits) == 2 * 4 * 2 * 7  # markerset x category x db x prior
    assert not list((runs / "paper").rglob("metrics.json"))
    assert not (runs / "cache").exists()  # no motion loaded, no prior fitted
    take_of = {c.key: c.take_id for c in Catalog.read(data_dir).clips}
    for path in splits:
        for fold in json.loads(path.read_text())["folds"]:
            assert fold["test"] and fold["train"]
            assert not {take_of[k] for k in fold["test"]} & {take_of[k] for k in fold["train"]}


def test_metrics_on_a_known_trajectory():
    """Synthetic ground truth: p(t) = a t^3 / 6 has jerk a everywhere; a perfect
    reconstruction has zero MPJPE and MPJRE."""
    fps, a = 120.0, 7.0
    t = np.arange(240) / fps
    p = np.zeros((240, 2, 3))
    p[:, 1, 0] = a * t**3 / 6
    assert jerk(p, fps) == pytest.approx(a / 2, rel=1e-6)  # joint 0 still: mean over 2 joints


def test_a_perfect_reconstruction_scores_zero(catalog):
    clip = catalog.select(category="walking").clips[0]
    ref = catalog.load(clip, fps=60).slice(0, 30)
    e = sequence_errors(ref, ref.local_rotations, ref.root_positions)
    assert np.abs(e.rot_deg).max() < 1e-4 and e.pos_cm.max() < 1e-8
    assert e.rotvec_abs_deg.max() < 1e-6
    assert e.jerk[0] == pytest.approx(e.jerk[1])
    assert e.rot_deg.shape[1] == len(canonical.JOINTS)


TINY = [
    "data=golf",
    "data.fps=30",
    "data.max_windows=800",
    "eval.max_test_clips=2",
    "eval.max_test_seconds=0.5",
    "eval.folds=2",
    "eval.progress=false",
    "eval.figures=false",
    "++prior.n_components=2",
    "++prior.max_iter=4",
    "recon=gn",
    "recon.max_iter=5",
]


def _job(overrides: list[str], tmp_path, name: str) -> dict:
    from hydra import compose, initialize_config_dir

    from motionprior.data.paths import config_dir
    from motionprior.evaluation.job import run_job

    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        cfg = compose("config", overrides=[*TINY, *overrides, f"paths.runs={tmp_path}"])
    out = tmp_path / name
    m = run_job(cfg, out)
    splits = json.loads((out / "splits.json").read_text())
    assert [k for f in splits["folds"] for k in f["test"]] == list(m["per_clip_deg"])
    return m


def test_every_job_averages_over_the_same_21_joints_and_no_prior_ignores_the_db(tmp_path):
    runs = {
        (prior, db): _job([f"prior={prior}", f"data.db={db}"], tmp_path, f"{prior}-{db}")
        for prior in ("none", "fa")
        for db in ("self", "whole")
    }
    joints = list(canonical.JOINTS[1:])
    assert all(m["joints"] == joints for m in runs.values())
    # the no-prior rows cannot depend on the database: same clips, same joints, same error
    a, b = runs[("none", "self")], runs[("none", "whole")]
    assert a["per_clip_deg"].keys() == b["per_clip_deg"].keys()
    assert a["err_deg"] == pytest.approx(b["err_deg"], rel=1e-6)  # to solver round-off
    for m in runs.values():
        for key in ("mpjpe_cm", "mpjre_deg", "jerk", "err_deg_free"):
            assert np.isfinite(m[key]) and m[key] >= 0, key
        assert "head" not in m["joints_free"] and "spine" in m["joints_free"]  # sparse6


def test_template_skeleton_replaces_the_oracle_bones(tmp_path):
    own = _job(["prior=fa"], tmp_path, "subject")
    tpl = _job(["prior=fa", "eval.skeleton=template"], tmp_path, "template")
    assert tpl["job"]["skeleton"] == "template" and own["job"]["skeleton"] == "subject"
    # the golf subjects are not the template's size: their joints land elsewhere
    assert tpl["mpjpe_cm"] > own["mpjpe_cm"]


def test_a_cell_the_protocol_cannot_fill_prints_n_a():
    from motionprior.evaluation.tables import tables

    job = {"prior": "fa", "category": "golf", "markerset": "sparse6"}
    jobs = [
        {**job, "db": "self", "metrics": {"skipped": "fold 0 leaves 1 training take"}},
        {**job, "db": "whole", "metrics": {"err_deg": 9.5}},
    ]
    md = tables(jobs, "3-only")["table3"][0]
    assert "| Factor Analysis | Self db | — | — | — | n/a |" in md
    assert "|  | Whole db | — | — | — | 9.50 |" in md


def test_reconstructing_a_catalog_clip_holds_out_its_whole_take(catalog, tmp_path):
    """motionprior-reconstruct input=02_01.amc must not train on TMoCo's 02_01.bvh."""
    from hydra import compose, initialize_config_dir

    from motionprior.data.paths import config_dir
    from motionprior.reconstruct import training_clips

    amc = next(c for c in catalog.clips if c.take_id == "cmu:02_01" and c.path.endswith(".amc"))
    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        cfg = compose(
            "reconstruct", overrides=["data=walking", "data.db=self", f"paths.runs={tmp_path}"]
        )
    train = training_clips(cfg, catalog, {amc.key})
    assert len(train) == len(catalog.select(category="walking").clips) - 2
    assert all(c.take_id != "cmu:02_01" for c in train)
