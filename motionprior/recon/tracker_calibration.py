"""Tracker calibration: bone lengths and each 6-DoF tracker's mounting on its segment.

A tracker strapped on segment j reads, per frame, R_obs = R_j R_m and p_obs = p_j + R_j o_m
(R_j, p_j: the joint's global rotation and position; R_m, o_m: the unknown mounting rotation
and offset in the joint's frame). On a calibration window (the first seconds of the take, and
a T-pose frame when the user stood in one) this module estimates the body (one length scale
per group of bones, `body_prior.TRACKER_GROUPS`), every o_m and R_m, jointly with the window's
poses, by alternating least squares:

1. poses given the body: the window's frames are tracked (then re-solved, batched) by the MAP
   solver with the current body, offsets, and the readings' rotations corrected by R_m;
2. body given the poses: one linear least-squares solve for group scales and offsets (the
   markers' positions are linear in them with the rotations fixed), under the proportions
   prior (`body_prior.BodyPrior`: what six trackers cannot see, such as the upper-arm /
   forearm split, comes from the catalog's subjects) and a Gaussian on the offsets;
3. mounting rotations given the poses: R_m = the chordal mean of R_j(q_t)^T R_obs,t.

With a T-pose frame the mounting rotations come from it directly (every canonical joint frame
is the body's heading there; the heading from the wrists' line): they are then kept. Without
one only the prior and the positions pull the poses away from the readings' rotations, so R_m
is weakly determined (report: `mount_from_tpose`). Everything is deterministic (no clocks,
no random draws): two runs on the same input give the same calibration.

`TrackerCalibration.correct(positions, rotations)` turns readings into the joints' own
positions and rotations (R_j = R_obs R_m^T, p_j = p_obs - R_j o_m), which the solver then reads
as trackers on the joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from motionprior.data import canonical
from motionprior.data.skeleton import Skeleton
from motionprior.features import PoseFeaturizer
from motionprior.recon.body_prior import TRACKER_GROUPS, BodyPrior, group_lengths
from motionprior.recon.calibration import _body_jacobian, body_basis, skeleton_with_bones
from motionprior.recon.config import ReconConfig
from motionprior.recon.energy import FrameEnergy
from motionprior.recon.markers import Marker, Markerset
from motionprior.recon.reconstructor import Reconstructor, _wrap_rotvecs
from motionprior.recon.solvers.gauss_newton import solve_frame


@dataclass
class TrackerCalibration:
    """A calibrated subject for 6-DoF trackers.

    skeleton: the canonical body with the calibrated bones.
    offsets:  (M, 3) tracker offsets in their joints' frames (metres).
    mounts:   (M, 3, 3) tracker rotations in their joints' frames.
    scales:   group -> length over the initial body's.
    rms_mm / rms_deg: position / orientation residual per round (first: the initial body).
    frames:   calibration frames used; mount_from_tpose: whether R_m came from a T-pose.
    """

    skeleton: Skeleton
    offsets: np.ndarray
    mounts: np.ndarray
    scales: dict[str, float]
    rms_mm: list[float]
    rms_deg: list[float]
    frames: int
    mount_from_tpose: bool

    def correct(
        self, positions: np.ndarray, rotations: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Readings (T, M, 3), (T, M, 3, 3) (NaN missing) -> the joints' positions, rotations."""
        rot = rotations @ np.swapaxes(self.mounts, -1, -2)[None]
        pos = positions - (rot @ self.offsets[None, :, :, None])[..., 0]
        return pos, rot

    def as_dict(self) -> dict:
        """JSON-ready summary (bone lengths in metres, offsets in metres, residuals)."""
        names = self.skeleton.joint_names
        return {
            "kind": "trackers",
            "frames": self.frames,
            "mount_from_tpose": self.mount_from_tpose,
            "bone_lengths_m": {
                n: float(np.linalg.norm(self.skeleton.offsets[j])) for j, n in enumerate(names) if j
            },
            "scales": self.scales,
            "offsets_m": self.offsets.tolist(),
            "mount_deg": [
                float(np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))))
                for r in self.mounts
            ],
            "rms_mm": self.rms_mm,
            "rms_deg": self.rms_deg,
        }


def tpose_heading(positions: np.ndarray, markerset: Markerset) -> np.ndarray | None:
    """(3, 3) the body's heading in a T-pose frame (M, 3): +X from the right to the left wrist
    (horizontal), Y up, Z = X x Y; None without both wrists seen."""
    names = markerset.names
    joints = [m.joint for m in markerset.markers]
    if "l_wrist" not in joints or "r_wrist" not in joints:
        return None
    lw, rw = positions[joints.index("l_wrist")], positions[joints.index("r_wrist")]
    x = lw - rw
    x[1] = 0.0
    if not np.isfinite(x).all() or np.linalg.norm(x) < 0.2:
        return None
    del names
    x /= np.linalg.norm(x)
    y = np.array([0.0, 1.0, 0.0])
    return np.stack([x, y, np.cross(x, y)], axis=1)


def chordal_mean(rots: np.ndarray) -> np.ndarray:
    """(3, 3) the rotation nearest (Frobenius) to the mean of (N, 3, 3) rotations."""
    u, _, vt = np.linalg.svd(rots.sum(0))
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


def calibrate_trackers(
    positions: np.ndarray,
    rotations: np.ndarray,
    markerset: Markerset,
    featurizer: PoseFeaturizer,
    prior: torch.nn.Module | None,
    skeleton: Skeleton,
    config: ReconConfig,
    *,
    tpose: tuple[np.ndarray, np.ndarray] | None = None,
    body_prior: BodyPrior | None = None,
    rounds: int = 4,
    sigma_offset: float = 0.05,
    sigma_scale: float = 0.15,
    tpose_weight: float = 10.0,
    hold_tpose: bool = False,
    max_iter: int = 10,
) -> TrackerCalibration:
    """Calibrate body, offsets and mounts on (N, M, 3) positions and (N, M, 3, 3) rotations
    of `markerset`'s trackers (metres, Y up, NaN missing), from `skeleton` (the initial body).

    tpose: one frame (M, 3), (M, 3, 3) of the subject in the canonical T-pose (prepended to
    the window; its mounts kept; hold_tpose: its joint rotations held at the T-pose, its samples
    weighted `tpose_weight` -- exact only for an exact T-pose: with the evaluation's 4 deg per
    joint the limb bones came out worse, so off by default). body_prior: proportions prior
    (else an independent sd `sigma_scale` per group scale). sigma_offset: sd (metres) of the
    offsets around the set's. (A joint Levenberg-Marquardt on poses and body together after
    the alternation, as recon/calibration.py has, was tried: on three walking clips of the
    evaluation, 4 cm / 20 deg strapped, it left the limb bones further off, elbows 30-50%
    against 10-20%, so it is not here.)
    """
    N, M = positions.shape[:2]
    if rotations is None or rotations.shape != (N, M, 3, 3):
        raise ValueError("tracker calibration needs orientations (N, M, 3, 3)")
    groups = TRACKER_GROUPS if body_prior is None else body_prior.groups
    mounts = np.repeat(np.eye(3)[None], M, 0)
    heading = None if tpose is None else tpose_heading(tpose[0], markerset)
    if heading is not None:
        seen = np.isfinite(tpose[1]).all((-1, -2))
        mounts[seen] = heading.T[None] @ tpose[1][seen]
        positions = np.concatenate([tpose[0][None], positions])
        rotations = np.concatenate([tpose[1][None], rotations])
        N += 1
    seen = np.isfinite(positions).all(-1) & np.isfinite(rotations).all((-1, -2))
    if seen.sum() < 3 * M:
        raise ValueError("too few tracker samples to calibrate on")
    cfg = ReconConfig(**{**config.__dict__, "solver": "gn"})
    joints = np.array([canonical.INDEX[m.joint] for m in markerset.markers])
    off0 = np.array([m.offset for m in markerset.markers], dtype=np.float64)
    layer_set = Markerset(
        markerset.name, tuple(Marker(m.name, m.part, m.joint, m.offset) for m in markerset.markers)
    )
    rec = Reconstructor(featurizer, prior, layer_set, skeleton, cfg)
    basis, _ = body_basis(skeleton, groups)
    nb = basis.shape[1]
    L0 = group_lengths(skeleton, groups)
    J = skeleton.num_joints
    x = torch.cat([torch.ones(nb, dtype=torch.float64), torch.as_tensor(off0).reshape(-1)])
    c_pos = torch.nan_to_num(torch.as_tensor(positions))
    weight = torch.as_tensor(seen, dtype=torch.float64)
    prior1 = rec.by_history[0][0] if rec.by_history else None
    history = torch.zeros(N, 0, dtype=torch.float64)

    def apply(x: torch.Tensor) -> Skeleton:
        rec.marker_layer.offsets.copy_(x[nb:].reshape(M, 3))
        return skeleton_with_bones(skeleton, (basis @ x[:nb]).reshape(J - 1, 3).numpy())

    def corrected_rot() -> torch.Tensor:
        r = np.where(seen[..., None, None], rotations, np.eye(3))
        return torch.as_tensor(r @ np.swapaxes(mounts, -1, -2)[None])

    def forward(q: torch.Tensor, body: Skeleton):
        energy = FrameEnergy(rec, [body] * N)
        with torch.no_grad():
            pos, glob = rec.fk(q[:, :3], energy.rotations(q), energy.offsets)
            mp, mr = rec.marker_layer(pos, glob)
        return glob, mp.numpy(), mr.numpy()

    def residuals(q: torch.Tensor, body: Skeleton) -> tuple[float, float]:
        _, mp, mr = forward(q, body)
        d = (mp - positions)[seen]
        rel = np.swapaxes(mr @ mounts[None], -1, -2) @ np.where(
            seen[..., None, None], rotations, np.eye(3)
        )
        ang = np.arccos(np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1) / 2, -1, 1))[seen]
        return float(np.sqrt((d**2).sum(-1).mean()) * 1e3), float(
            np.degrees(np.sqrt((ang**2).mean()))
        )

    body = apply(x)
    # first poses: track the frames with the initial body (warm starts, the temporal prior)
    solver = rec.start([skeleton])
    c_rot = corrected_rot()
    q = torch.stack(
        [solver.step(torch.as_tensor(positions[t][None]), c_rot[t][None]).q[0] for t in range(N)]
    )
    hold = heading is not None and hold_tpose
    if hold:  # the T-pose frame keeps the T-pose: only its root moves
        q[0, 3:6] = torch.as_tensor(Rotation.from_matrix(heading).as_rotvec())
        q[0, 6:] = 0.0
        weight[0] *= tpose_weight
    rms = [residuals(q, body)]
    for _ in range(rounds):
        glob, _, _ = forward(q, body)
        size = float((group_lengths(body, groups)).sum())
        x, root0 = _tracker_body_step(
            q[:, :3], glob, skeleton, joints, basis, c_pos, weight, cfg.sigma_p,
            _scale_prior(body_prior, skeleton, size, L0, sigma_scale), off0, sigma_offset,
            hold,
        )  # fmt: skip
        body = apply(x)
        energy = FrameEnergy(rec, [body] * N)
        c_rot = corrected_rot()
        res = solve_frame(energy, q, c_pos, c_rot, weight, history, prior1, cfg, max_iter)
        q_new = _wrap_rotvecs(res.x.detach())
        if hold:
            q_new[0] = q[0]
            q_new[0, :3] = root0
        q = q_new
        if heading is None:  # mounts from the poses (the readings' rotations vs the joints')
            glob, _, _ = forward(q, body)
            for m in range(M):
                ok = seen[:, m]
                rel = np.swapaxes(glob[ok, joints[m]].numpy(), -1, -2) @ rotations[ok, m]
                mounts[m] = chordal_mean(rel)
        rms.append(residuals(q, body))
    scales = {g: float(v) for g, v in zip(groups, x[:nb].numpy(), strict=True)}
    return TrackerCalibration(
        body,
        x[nb:].reshape(M, 3).numpy().copy(),
        mounts,
        scales,
        [r[0] for r in rms],
        [r[1] for r in rms],
        N,
        heading is not None,
    )


def _scale_prior(
    body_prior: BodyPrior | None, base: Skeleton, size: float, L0: np.ndarray, sd: float
) -> tuple[np.ndarray, np.ndarray]:
    """(mean (G,), precision (G, G)) of the group scales: the proportions prior at the
    subject's current size, or independent N(current uniform scale, sd^2)."""
    if body_prior is not None:
        return body_prior.scale_prior(base, size)
    s = size / L0.sum()
    return np.full(len(L0), s), np.eye(len(L0)) / sd**2


def _tracker_body_step(
    root: torch.Tensor,
    glob: torch.Tensor,
    base: Skeleton,
    joints: np.ndarray,
    basis: torch.Tensor,
    c_pos: torch.Tensor,
    weight: torch.Tensor,
    sigma_p: float,
    scale_prior: tuple[np.ndarray, np.ndarray],
    off0: np.ndarray,
    sigma_offset: float,
    free_root0: bool = False,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Group scales and offsets (n_z + 3 M,) minimising the position residual with the poses
    fixed (root (N, 3), glob (N, J, 3, 3)) under the scale prior (mean, precision) and
    N(off0, sigma_offset^2) on the offsets: one linear least-squares solve."""
    N, M = c_pos.shape[:2]
    nz = basis.shape[1]
    jac = _body_jacobian(glob, base, joints, basis)  # (N, M, 3, n_z + 3M)
    if free_root0:  # frame 0's root position as 3 more unknowns
        extra = jac.new_zeros(N, M, 3, 3)
        extra[0] = torch.eye(3, dtype=jac.dtype)
        jac = torch.cat([jac, extra], -1)
        root = root.clone()
        root[0] = 0.0
    sw = (weight.sqrt() / sigma_p)[..., None, None]
    a = (jac * sw).reshape(N * M * 3, -1)
    b = ((c_pos - root[:, None]) * sw[..., 0]).reshape(-1)
    mean, prec = scale_prior
    u = torch.as_tensor(np.linalg.cholesky(prec).T)  # prec = u^T u
    reg_z = torch.cat([u, torch.zeros(nz, 3 * M, dtype=torch.float64)], 1)
    reg_o = (
        torch.cat(
            [torch.zeros(3 * M, nz, dtype=torch.float64), torch.eye(3 * M, dtype=torch.float64)], 1
        )
        / sigma_offset
    )
    reg = torch.cat([reg_z, reg_o])
    if free_root0:
        reg = torch.cat([reg, reg.new_zeros(reg.shape[0], 3)], 1)
    a = torch.cat([a, reg])
    b = torch.cat([b, u @ torch.as_tensor(mean), torch.as_tensor(off0).reshape(-1) / sigma_offset])
    sol = torch.linalg.lstsq(a, b[:, None]).solution[:, 0]
    n = nz + 3 * M
    return sol[:n], (sol[n:] if free_root0 else root[0])
