"""A prior over body proportions, learned from the catalog's subjects (their canonical skeletons).

Six trackers see a limb's total length, not how it splits (upper arm / forearm, the spine's
joints): those fall back to population statistics. For each subject (canonical skeleton) the
group lengths L_g (summed bone lengths of the joints of group g, `TRACKER_GROUPS`) are
normalised by the subject's size S = sum_g L_g, and the log proportions p_g = log(L_g / S) are
modelled as a Gaussian whose covariance is a PCA of the subjects' deviations (the top
`n_components` directions) plus an isotropic floor (`floor_sd`, so that a group the catalog
holds exactly fixed, e.g. left = right in a symmetric rig, can still move when the data says
so). Left / right groups covary strongly in the data, so the prior is also the symmetry prior.

    bp = fit_body_prior([m.skeleton for m in train_motions])
    mean, precision = bp.scale_prior(base, size)     # a Gaussian over group scales (vs base)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motionprior.data.skeleton import Skeleton

#: the body's unknowns for tracker calibration: one length scale per group of bones. Finer than
#: the skin-marker groups: the prior, not a shared scale, decides how a chain splits.
TRACKER_GROUPS: dict[str, tuple[str, ...]] = {
    "l_hip": ("l_hip",),
    "r_hip": ("r_hip",),
    "l_thigh": ("l_knee",),
    "r_thigh": ("r_knee",),
    "l_shank": ("l_ankle",),
    "r_shank": ("r_ankle",),
    "foot": ("l_toe", "r_toe"),
    "spine": ("spine", "spine1", "spine2"),
    "neck": ("neck",),
    "head": ("head",),
    "collar": ("l_collar", "r_collar"),
    "l_clavicle": ("l_shoulder",),
    "r_clavicle": ("r_shoulder",),
    "l_upper_arm": ("l_elbow",),
    "r_upper_arm": ("r_elbow",),
    "l_forearm": ("l_wrist",),
    "r_forearm": ("r_wrist",),
}


#: shortest group length (metres) the proportions are taken of
MIN_LENGTH = 0.01


def group_lengths(skeleton: Skeleton, groups: dict[str, tuple[str, ...]]) -> np.ndarray:
    """(G,) summed bone lengths (metres) of each group's joints."""
    return np.array(
        [
            sum(np.linalg.norm(skeleton.offsets[skeleton.index(n)]) for n in js)
            for js in groups.values()
        ]
    )


@dataclass
class BodyPrior:
    """Gaussian over log proportions p = log(L_g / sum L): mean (G,), cov (G, G)."""

    groups: dict[str, tuple[str, ...]]
    mean: np.ndarray
    cov: np.ndarray
    subjects: int

    def proportions(self) -> np.ndarray:
        """(G,) the mean body's group lengths over its size."""
        p = np.exp(self.mean)
        return p / p.sum()

    def scale_prior(self, base: Skeleton, size: float) -> tuple[np.ndarray, np.ndarray]:
        """A Gaussian over z (G,), the group scales against `base` (L_g = z_g L0_g), for a
        subject of size `size` (sum of group lengths, metres): mean (G,) and precision (G, G),
        by linearising p around the mean (dL_g = L_g dp_g)."""
        L0 = np.maximum(group_lengths(base, self.groups), MIN_LENGTH)
        target = size * self.proportions()
        jac = np.diag(target / L0)  # dz / dp
        cov = jac @ self.cov @ jac.T
        return target / L0, np.linalg.inv(cov)

    def log_density(self, lengths: np.ndarray) -> float:
        """Unnormalised log density of (G,) group lengths' proportions (for checks)."""
        p = np.log(lengths / lengths.sum()) - self.mean
        return float(-0.5 * p @ np.linalg.solve(self.cov, p))


def unique_subjects(skeletons: list[Skeleton], decimals: int = 3) -> list[Skeleton]:
    """The distinct bodies among `skeletons` (bone offsets equal to `decimals` metres)."""
    seen, out = set(), []
    for s in skeletons:
        key = tuple(np.round(s.offsets, decimals).ravel())
        if key not in seen:
            seen.add(key)
            out.append(s)
    return out


def fit_body_prior(
    skeletons: list[Skeleton],
    groups: dict[str, tuple[str, ...]] = TRACKER_GROUPS,
    n_components: int = 3,
    floor_sd: float = 0.02,
) -> BodyPrior:
    """The proportions prior of the distinct subjects among `skeletons` (canonical bodies).

    n_components: PCA directions kept; floor_sd: the isotropic sd (log units, ~2%) added."""
    subjects = unique_subjects(skeletons)
    if not subjects:
        raise ValueError("fit_body_prior: no skeletons")
    # a rig may put two canonical joints at one place (a zero neck): floored at MIN_LENGTH
    L = np.maximum(np.stack([group_lengths(s, groups) for s in subjects]), MIN_LENGTH)
    P = np.log(L / L.sum(1, keepdims=True))
    mean = P.mean(0)
    cov = np.eye(len(groups)) * floor_sd**2
    if len(subjects) > 1:
        dev = P - mean
        _, s, vt = np.linalg.svd(dev, full_matrices=False)
        k = min(n_components, len(subjects) - 1)
        var = s[:k] ** 2 / (len(subjects) - 1)
        cov += (vt[:k].T * var) @ vt[:k]
    return BodyPrior(dict(groups), mean, cov, len(subjects))
