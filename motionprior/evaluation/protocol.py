"""Databases and folds: which clips train the prior and which are reconstructed.

`self`  database: clips of the test clip's category only (walking, jumping, punching, golf).
`whole` database: every clip of the catalog, of every category (the paper's 1.1M poses).

Folds hold out whole *groups*, never single files:

- `group="take"` (the paper's protocol): a take is one recorded performance (the catalog's
  `take` column). CMU 01_01 and 02_01 each stand in two files (ASF/AMC and a BVH); both files
  of a take always land in the same fold and neither trains the prior that reconstructs it.
- `group="source"` (stricter): a source is one capture setup or repository (the `source`
  column). Sources that share a take (the CMU trials in two repositories) form one group, so
  holding out a source never leaves its twin take in the training set. This shows what a user
  gets on a capture setup the prior has never seen.

`folds="loo"` gives every group its own fold (the paper's leave-one-out); an integer k gives
k-fold over groups (faster). Folds are assigned once over the test clips of all four paper
categories together, so in the whole database the four categories' fold-f jobs share one
training set (and one cached prior).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from motionprior.data.catalog import Catalog, Clip

PAPER_CATEGORIES = ("walking", "jumping", "punching", "golf")
GROUPS = ("take", "source")
DATABASES = ("self", "whole")


class TooFewTrainingTakes(ValueError):
    """A fold whose training database is (nearly) empty: the cell has no answer."""


@dataclass(frozen=True)
class Split:
    fold: int
    test: tuple[Clip, ...]
    train: tuple[Clip, ...]

    def as_dict(self) -> dict:
        return {
            "fold": self.fold,
            "test": [c.key for c in self.test],
            "train": [c.key for c in self.train],
        }


def group_ids(catalog: Catalog, group: str) -> dict[str, str]:
    """clip key -> the id of the group it is held out with (its take, or its source group)."""
    if group == "take":
        return {c.key: c.take_id for c in catalog.clips}
    if group != "source":
        raise ValueError(f"eval.group must be one of {list(GROUPS)}, got {group!r}")
    # union-find over sources: two sources holding files of one take are one group
    parent: dict[str, str] = {}

    def find(s: str) -> str:
        while parent.setdefault(s, s) != s:
            s = parent[s]
        return s

    first_source: dict[str, str] = {}
    for c in catalog.clips:
        src = c.source or c.key
        other = first_source.setdefault(c.take_id, src)
        a, b = find(src), find(other)
        if a != b:
            parent[max(a, b)] = min(a, b)
    members: dict[str, set[str]] = {}
    for s in list(parent):
        members.setdefault(find(s), set()).add(s)
    name = {root: "+".join(sorted(ss)) for root, ss in members.items()}
    return {c.key: name[find(c.source or c.key)] for c in catalog.clips}


def test_clips(catalog: Catalog, category: str, max_clips: int | None, seed: int) -> list[Clip]:
    """The clips of `category` to reconstruct: all, or `max_clips` of them spread over rigs."""
    clips = catalog.select(category=category).clips
    if not clips:
        raise ValueError(f"no clips of category {category!r} in the catalog at {catalog.root}")
    if max_clips is None or max_clips >= len(clips):
        return clips
    rng = np.random.default_rng(seed)
    by_rig: dict[str, list[Clip]] = {}
    for c in clips:
        by_rig.setdefault(c.skeleton, []).append(c)
    for group in by_rig.values():
        rng.shuffle(group)
    picked: list[Clip] = []
    while len(picked) < max_clips:  # round robin over rigs, so small rigs are represented
        for group in by_rig.values():
            if group and len(picked) < max_clips:
                picked.append(group.pop())
    order = {c.key: i for i, c in enumerate(clips)}
    return sorted(picked, key=lambda c: order[c.key])


def assign_folds(
    catalog: Catalog,
    folds: int | str,
    max_test_clips: int | None,
    seed: int,
    category: str,
    group: str = "take",
) -> dict[str, int]:
    """group id -> fold, for the groups of the test clips of every paper category.

    k-fold: each category's (not yet assigned) groups are permuted and dealt round robin over
    the k folds; leave-one-out: every group its own fold, numbered across categories.
    """
    if folds != "loo" and (isinstance(folds, bool) or not str(folds).isdigit() or int(folds) < 1):
        raise ValueError(f"eval.folds must be 'loo' or a positive integer, got {folds!r}")
    gid = group_ids(catalog, group)
    cats = list(PAPER_CATEGORIES) + ([category] if category not in PAPER_CATEGORIES else [])
    out: dict[str, int] = {}
    for cat in cats:
        if not catalog.select(category=cat).clips:
            continue
        groups: list[str] = []
        for c in test_clips(catalog, cat, max_test_clips, seed):
            if gid[c.key] not in out and gid[c.key] not in groups:
                groups.append(gid[c.key])
        if folds == "loo":
            for g in groups:
                out[g] = len(set(out.values()))
            continue
        order = np.random.default_rng(seed).permutation(len(groups))
        for rank, i in enumerate(order):
            out[groups[i]] = rank % int(folds)
    return out


def database_clips(catalog: Catalog, category: str, db: str) -> list[Clip]:
    """The clips a prior of `category` may train on: `self` the category's, `whole` all."""
    if db not in DATABASES:
        raise ValueError(f"data.db must be one of {list(DATABASES)}, got {db!r}")
    return list(catalog.clips) if db == "whole" else catalog.select(category=category).clips


def make_splits(
    catalog: Catalog,
    category: str,
    db: str,
    folds: int | str = 5,
    max_test_clips: int | None = None,
    seed: int = 0,
    group: str = "take",
    min_train_takes: int = 2,
) -> list[Split]:
    """Train/test splits for one category and database.

    Fold f reconstructs the category's test clips whose group is in fold f and trains on the
    database's clips whose group is not in fold f: `self` the category's other groups,
    `whole` every other group of the catalog. A fold whose training clips hold fewer
    than `min_train_takes` takes raises TooFewTrainingTakes (a prior of one performance is a
    template, not a statistical model: under `group="source"` the cell is marked, not filled;
    under `group="take"` it is a ValueError, too many folds for the category).
    """
    pool = database_clips(catalog, category, db)
    gid = group_ids(catalog, group)
    fold_of = assign_folds(catalog, folds, max_test_clips, seed, category, group)
    tests = test_clips(catalog, category, max_test_clips, seed)
    splits = []
    for f in sorted({fold_of[gid[c.key]] for c in tests}):
        test = tuple(c for c in tests if fold_of[gid[c.key]] == f)
        held = {g for g, k in fold_of.items() if k == f}
        train = tuple(c for c in pool if gid[c.key] not in held)
        takes = {c.take_id for c in train}
        if len(takes) < min_train_takes:
            # by source, a category may simply come from too few setups: the cell is n/a; by
            # take, too few takes for the folds is a mistake in the options
            error = TooFewTrainingTakes if group == "source" else ValueError
            held_txt = (
                f" (sources held out: {', '.join(sorted(held))})" if group == "source" else ""
            )
            raise error(
                f"fold {f} of {category}/{db} leaves {len(takes)} training take(s), fewer than "
                f"eval.min_train_takes={min_train_takes}{held_txt}"
            )
        splits.append(Split(f, test, train))
    return splits


def check_disjoint(splits: Sequence[Split]) -> None:
    """Raise if any fold's test takes appear among its training takes (a leak)."""
    for s in splits:
        leak = {c.take_id for c in s.test} & {c.take_id for c in s.train}
        if leak:
            raise AssertionError(f"fold {s.fold}: takes {sorted(leak)} are in test and train")
