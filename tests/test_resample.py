"""Recording.resample against scipy's Slerp and numpy's interp (trusted peers), on synthetic
trajectories (labelled synthetic: a known ground truth is needed), with gaps."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from motionprior.data.io.marker_data import Recording


def _recording(T=50, M=3, fps=240.0, seed=0):
    rng = np.random.default_rng(seed)
    pos = np.cumsum(rng.normal(scale=0.01, size=(T, M, 3)), 0)
    rv = np.cumsum(rng.normal(scale=0.05, size=(T, M, 3)), 0)
    rot = Rotation.from_rotvec(rv.reshape(-1, 3)).as_matrix().reshape(T, M, 3, 3)
    return Recording(pos, rot, [f"m{i}" for i in range(M)], fps)


def test_resample_matches_interp_and_slerp():
    rec = _recording()
    out = rec.resample(100.0)
    t_old = np.arange(rec.num_frames) / rec.fps
    t_new = np.arange(out.num_frames) / out.fps
    assert out.fps == 100.0 and t_new[-1] <= t_old[-1] + 1e-12
    assert out.num_frames == int(np.floor(t_old[-1] * 100.0 + 1e-9)) + 1
    for m in range(rec.num_markers):
        for k in range(3):
            np.testing.assert_allclose(
                out.positions[:, m, k], np.interp(t_new, t_old, rec.positions[:, m, k]), atol=1e-12
            )
        slerp = Slerp(t_old, Rotation.from_matrix(rec.rotations[:, m]))
        np.testing.assert_allclose(out.rotations[:, m], slerp(t_new).as_matrix(), atol=1e-9)


def test_halving_the_rate_keeps_every_other_frame_and_gaps_stay_gaps():
    rec = _recording()
    rec.positions[10:13, 1] = np.nan
    rec.rotations[10:13, 1] = np.nan
    out = rec.resample(120.0)
    np.testing.assert_allclose(out.positions[:, 0], rec.positions[::2, 0], atol=1e-12)
    np.testing.assert_allclose(out.rotations[:, 2], rec.rotations[::2, 2], atol=1e-12)
    miss = ~np.isfinite(out.positions[:, 1]).all(-1)
    assert miss[5] and miss[6] and not miss[4] and not miss[7]  # frames 10, 12 of the old
    assert not np.isfinite(out.rotations[5:7, 1]).any()
    assert rec.resample(240.0) is rec
