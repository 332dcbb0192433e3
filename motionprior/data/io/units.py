"""Length units of motion files, and a guess when a file does not say."""

from __future__ import annotations

import numpy as np

# metres per file unit. CMU's ASF "length 0.45" means one unit is 1/0.45 inch.
UNITS = {
    "m": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "inch": 0.0254,
    "cmu": 0.0254 / 0.45,
}


def unit_scale(units: str | float) -> float:
    if isinstance(units, (int, float)):
        if not units > 0:
            raise ValueError(f"unit scale must be positive, got {units}")
        return float(units)
    try:
        return UNITS[units]
    except KeyError:
        raise ValueError(
            f"unknown units {units!r}; use one of {sorted(UNITS)} or a float"
        ) from None


def guess_units(longest_chain: float) -> str:
    """Guess a BVH file's length unit from its longest root-to-leaf chain in file units.

    An adult's longest chain (root to a fingertip or toe) is about 0.9-1.2 m: ~1 in metres,
    ~19 in CMU units, ~100 in cm, ~1000 in mm. Inches are never guessed (pass units="inch").
    """
    if longest_chain < 4:
        return "m"
    if longest_chain < 35:
        return "cmu"
    if longest_chain < 400:
        return "cm"
    return "mm"


def longest_chain(parents: list[int], offsets: np.ndarray, start: int = 0) -> float:
    """Longest sum of offset lengths on a path from joint `start` down to a leaf."""
    lengths = np.linalg.norm(offsets, axis=1)
    best = np.zeros(len(parents))
    for j in range(len(parents) - 1, -1, -1):  # children come after parents
        p = parents[j]
        if p >= 0 and j != start:
            best[p] = max(best[p], best[j] + lengths[j])
    return float(best[start])
