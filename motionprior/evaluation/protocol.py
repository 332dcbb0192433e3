"""Databases and folds: which clips train the prior and which are reconstructed.

`self`  database: clips of the test clip's category only (walking, jumping, punching, golf).
`whole` database: every clip of the catalog, of every category (the paper's 1.1M poses).
In both, the held-out clips are never in the training set. Folds are over the clips of the
category: `folds="loo"` is the paper's leave-one-out, an integer k gives k-fold (faster).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motionprior.catalog import Catalog, Clip

PAPER_CATEGORIES = ("walking", "jumping", "punching", "golf")


@dataclass(frozen=True)
class Split:
    fold: int
    test: tuple[Clip, ...]
    train: tuple[Clip, ...]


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


def make_splits(
    catalog: Catalog,
    category: str,
    db: str,
    folds: int | str = 5,
    max_test_clips: int | None = None,
    seed: int = 0,
) -> list[Split]:
    """Train/test splits for one category and database.

    Folds are assigned once over the test clips of all four paper categories together (each
    category's clips spread evenly over the k folds). `self`: fold f trains on the category's
    other clips. `whole`: fold f trains on every catalog clip except fold f's test clips of
    every category, so the four categories' fold-f jobs share one training set (and one cached
    prior) while no clip is ever in its own training set.
    """
    if db not in ("self", "whole"):
        raise ValueError(f"data.db must be 'self' or 'whole', got {db!r}")
    fold_of = assign_folds(catalog, folds, max_test_clips, seed, category)
    tests = [c for c in test_clips(catalog, category, max_test_clips, seed)]
    k = max(fold_of[c.key] for c in tests) + 1
    splits = []
    for f in range(k):
        group = tuple(c for c in tests if fold_of[c.key] == f)
        if not group:
            continue
        if db == "self":
            held = {c.key for c in group}
            train = tuple(c for c in catalog.select(category=category).clips if c.key not in held)
        else:
            held = {key for key, g in fold_of.items() if g == f}
            train = tuple(c for c in catalog.clips if c.key not in held)
        if not train:
            raise ValueError(f"fold {f} of {category}/{db} leaves no training clips")
        splits.append(Split(f, group, train))
    return splits


def assign_folds(
    catalog: Catalog, folds: int | str, max_test_clips: int | None, seed: int, category: str
) -> dict[str, int]:
    """clip key -> fold, for the test clips of every paper category (and `category`)."""
    cats = list(PAPER_CATEGORIES) + ([category] if category not in PAPER_CATEGORIES else [])
    out: dict[str, int] = {}
    offset = 0
    for cat in cats:
        if not catalog.select(category=cat).clips:
            continue
        tests = test_clips(catalog, cat, max_test_clips, seed)
        if folds == "loo":
            # leave-one-out: every test clip its own fold (numbered across categories)
            for i, c in enumerate(tests):
                out[c.key] = offset + i
            offset += len(tests)
            continue
        k = int(folds)
        if k < 1:
            raise ValueError(f"eval.folds must be 'loo' or a positive int, got {folds!r}")
        order = np.random.default_rng(seed).permutation(len(tests))
        for rank, i in enumerate(order):
            out[tests[i].key] = rank % k
    return out
