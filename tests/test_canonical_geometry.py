"""The canonical frames are geometry: hip line, hinge planes; and the convention-free metrics."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from motionprior.data import canonical
from motionprior.data.io import load_motion
from motionprior.data.retarget import native_fk, to_canonical
from motionprior.evaluation.metrics import bone_direction_errors, sequence_errors
from tests.samples import SMALL_AMC, SMALL_BVH

I = canonical.INDEX


def test_pelvis_x_is_the_hip_line_and_hinges_bend_in_their_plane(data_dir):
    for rel in (SMALL_BVH, SMALL_AMC):
        can = to_canonical(load_motion(data_dir / rel))
        pos, rot = native_fk(can)
        hips = pos[:, I["l_hip"]] - pos[:, I["r_hip"]]
        hips /= np.linalg.norm(hips, axis=-1, keepdims=True)
        assert np.abs(rot[:, I["pelvis"], :, 0] - hips).max() < 1e-9
        for hinge, axis in canonical.HINGES.values():
            # the hinge's rotation vector lies along the canonical axis where it is flexed
            rv = Rotation.from_matrix(can.local_rotations[:, I[hinge]]).as_rotvec()
            bent = np.linalg.norm(rv, axis=1) > np.deg2rad(20)
            cos = rv[bent] @ np.asarray(axis) / np.linalg.norm(rv[bent], axis=1)
            assert np.degrees(np.arccos(np.clip(cos, -1, 1))).mean() < 10, (rel, hinge)


def test_bone_direction_error_is_the_angle_between_bones():
    """Synthetic (known answer): a bone turned by 30 degrees about an axis across it."""
    p_ref = np.array([[[0, 0, 0], [0, 1, 0], [0, 2, 0.0]]])
    turn = Rotation.from_rotvec([np.deg2rad(30), 0, 0]).as_matrix()
    p_rec = p_ref.copy()
    p_rec[0, 2] = p_ref[0, 1] + turn @ (p_ref[0, 2] - p_ref[0, 1])
    err = bone_direction_errors(p_rec, p_ref, [-1, 0, 1])
    assert np.isnan(err[0, 0])
    assert abs(err[0, 1]) < 1e-9 and abs(err[0, 2] - 30.0) < 1e-9


def test_convention_free_metrics_of_a_turned_joint(data_dir):
    """Turning one joint's local rotation moves the world directions of its bones and the
    world orientation of it and everything below it, by the same angle at that joint."""
    ref = to_canonical(load_motion(data_dir / SMALL_BVH)).slice(0, 20)
    local = ref.local_rotations.copy()
    j = I["l_elbow"]
    local[:, j] = local[:, j] @ Rotation.from_rotvec([0, 0, np.deg2rad(10)]).as_matrix()
    e = sequence_errors(ref, local, ref.root_positions)
    assert np.allclose(e.seg_deg[:, j], 10.0, atol=1e-4)
    assert np.allclose(e.seg_deg[:, I["l_shoulder"]], 0.0, atol=1e-4)
    assert np.allclose(e.seg_deg[:, I["l_wrist"]], 10.0, atol=1e-4)
    assert np.nanmax(e.bone_deg[:, I["l_elbow"]]) < 1e-4  # the upper arm did not move
    assert np.nanmin(e.bone_deg[:, I["l_wrist"]]) > 0.1  # the forearm did
