"""Subject calibration: bone-length scales and marker offsets from the first frames of a take.

As production marker solvers do (calibrate proportions and marker offsets on a window of
frames, then track): on N calibration frames of a physical-marker recording, minimise

    sum_t sum_m |p_m(q_t; s, o) - c_tm|^2 / 2 sigma_p^2  -  sum_t log p(x(q_t))      (poses)
      + sum_m |o_m - o_m^0|^2 / 2 sigma_o^2  +  sum_g (s_g - 1)^2 / 2 sigma_s^2       (body)

over the N poses q_t, the bone-length scales s_g of a few symmetric segment groups (`GROUPS`,
relative to the initial body) and every marker's offset o_m in its joint's frame (o^0: the
marker set's guess). It alternates two exact block steps, each lowering the energy:

* poses, body fixed: the N frames are independent problems of the per-frame MAP energy (the
  prior, the marginal over one pose, regularises them), solved together by the batched
  Gauss-Newton of `motionprior.gauss_newton.solve_frame`;
* body, poses fixed: with the joint rotations fixed a marker's position is linear in the
  scales and its offset, p_tm = root_t + sum_k s_g(k) G_t,parent(k) b_k + G_t,j(m) o_m
  (b_k the initial bone offsets), so the body step is one linear least-squares solve.

The first poses come from tracking the N frames with the initial body (the template scaled to
the markers). Block-coordinate descent converges more slowly than a joint Gauss-Newton step
along directions that couple the blocks (a marker offset against a bone length); a fixed
number of rounds (`rounds`) is run, and the marker residual reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from motionprior import canonical
from motionprior.features import PoseFeaturizer
from motionprior.physical_markers import PhysicalMarkerset
from motionprior.reconstruct import FrameEnergy, ReconConfig, Reconstructor, _wrap_rotvecs
from motionprior.skeleton import Skeleton

#: bone-length groups: each scales the offsets (from their parents) of these joints; the
#: end sites of head, wrists and toes follow their joint's group
GROUPS: dict[str, tuple[str, ...]] = {
    "hips": ("l_hip", "r_hip"),
    "thigh": ("l_knee", "r_knee"),
    "shank": ("l_ankle", "r_ankle"),
    "foot": ("l_toe", "r_toe"),
    "spine": ("spine", "spine1", "spine2", "neck", "l_collar", "r_collar"),
    "head": ("head",),
    "shoulder": ("l_shoulder", "r_shoulder"),
    "upper_arm": ("l_elbow", "r_elbow"),
    "forearm": ("l_wrist", "r_wrist"),
}


@dataclass
class Calibration:
    """A calibrated subject.

    skeleton: the canonical body with the calibrated bone lengths.
    offsets:  (M, 3) marker offsets in their joints' frames, metres (the set's label order).
    scales:   group -> bone-length scale relative to the initial body.
    rms_mm:   per round, the RMS marker residual (mm) over the calibration frames.
    frames:   number of calibration frames.
    poses:    (N, n_q) the calibration frames' solved unknowns.
    """

    skeleton: Skeleton
    offsets: np.ndarray
    scales: dict[str, float]
    rms_mm: list[float]
    frames: int
    poses: np.ndarray


def group_of_joints(skeleton: Skeleton) -> np.ndarray:
    """(J,) group index of each joint's bone (-1 for the root)."""
    out = -np.ones(skeleton.num_joints, dtype=np.int64)
    for g, joints in enumerate(GROUPS.values()):
        for j in joints:
            out[skeleton.index(j)] = g
    return out


def scaled_skeleton(base: Skeleton, scales: np.ndarray) -> Skeleton:
    """`base` with each bone offset times its group's scale (scales (G,))."""
    group = group_of_joints(base)
    factor = np.where(group >= 0, scales[np.maximum(group, 0)], 1.0)
    ends = {k: v * factor[k] for k, v in base.end_sites.items()}
    return Skeleton(
        list(base.joint_names),
        list(base.parents),
        base.offsets * factor[:, None],
        list(base.channels),
        ends,
        base.name,
    )


def _body_step(
    root: np.ndarray,
    glob: np.ndarray,
    base: Skeleton,
    joints: np.ndarray,
    c_pos: np.ndarray,
    seen: np.ndarray,
    off0: np.ndarray,
    sigma_p: float,
    sigma_o: float,
    sigma_s: float,
    fit_scales: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Scales (G,) and offsets (M, 3) minimising the body energy with the rotations fixed.

    root (N, 3), glob (N, J, 3, 3) global joint rotations, joints (M,) marker joints, c_pos
    (N, M, 3) targets, seen (N, M) bool."""
    N, M = c_pos.shape[:2]
    G = len(GROUPS)
    group = group_of_joints(base)
    parents = base.parents
    # d p_tm / d s_g = sum over the bones k on the chain root..j(m) in group g of G_t,p(k) b_k
    bone = np.einsum("njab,jb->nja", glob[:, parents[1:]], base.offsets[1:])  # (N, J-1, 3)
    chain = np.zeros((M, base.num_joints), dtype=bool)
    for m, j in enumerate(joints):
        while j > 0:
            chain[m, j] = True
            j = parents[j]
    onehot = np.zeros((base.num_joints - 1, G))
    onehot[np.arange(base.num_joints - 1), np.maximum(group[1:], 0)] = group[1:] >= 0
    ds = np.einsum("nka,mk,kg->nmag", bone, chain[:, 1:].astype(float), onehot)  # (N, M, 3, G)
    do = glob[:, joints]  # (N, M, 3, 3): d p / d o_m
    rows_s = ds[seen]  # (R, 3, G)
    rows_o = do[seen]  # (R, 3, 3)
    m_of = np.broadcast_to(np.arange(M), (N, M))[seen]
    target = c_pos[seen] - root[np.nonzero(seen)[0]]  # (R, 3)
    R = rows_s.shape[0]
    n_x = G + 3 * M
    A = np.zeros((R, 3, n_x))
    if fit_scales:
        A[..., :G] = rows_s
        b = target
    else:
        b = target - rows_s.sum(-1)  # scales fixed at 1
    for k in range(3):
        A[np.arange(R), :, G + 3 * m_of + k] = rows_o[:, :, k]
    A = A.reshape(3 * R, n_x) / sigma_p
    b = b.reshape(3 * R) / sigma_p
    # priors on the body: offsets near the marker set's guess, scales near the initial body
    reg_a = [np.hstack([np.zeros((3 * M, G)), np.eye(3 * M) / sigma_o])]
    reg_b = [off0.ravel() / sigma_o]
    reg_s = np.zeros((G, n_x))
    reg_s[:, :G] = np.eye(G) / (sigma_s if fit_scales else 1e-6)
    reg_a.append(reg_s)
    reg_b.append(np.ones(G) / (sigma_s if fit_scales else 1e-6))
    A = np.vstack([A, *reg_a])
    b = np.concatenate([b, *reg_b])
    x = np.linalg.lstsq(A, b, rcond=None)[0]
    scales = x[:G] if fit_scales else np.ones(G)
    return scales, x[G:].reshape(M, 3)


def calibrate(
    positions: np.ndarray,
    physical: PhysicalMarkerset,
    featurizer: PoseFeaturizer,
    prior: torch.nn.Module | None,
    skeleton: Skeleton,
    config: ReconConfig,
    *,
    rounds: int = 8,
    fit_scales: bool = True,
    sigma_offset: float = 0.02,
    sigma_scale: float = 0.15,
    max_iter: int = 10,
) -> Calibration:
    """Calibrate the body and marker offsets on (N, M, 3) positions of `physical`'s labels
    (metres, Y up, NaN missing), starting from `skeleton` (canonical) and the set's offsets.

    config: the solver settings (sigma_p, prior weight, ...; solver gn is used for the pose
    step). fit_scales=False keeps the bone lengths (a known skeleton) and fits the offsets."""
    if positions.ndim != 3 or positions.shape[1:] != (len(physical), 3):
        raise ValueError(f"positions must be (N, {len(physical)}, 3), got {positions.shape}")
    seen = np.isfinite(positions).all(-1)
    if seen.sum() < 3 * len(physical):
        raise ValueError("too few marker samples to calibrate on")
    N = positions.shape[0]
    cfg = ReconConfig(**{**config.__dict__, "solver": "gn"})
    off0 = physical.offsets
    offsets = off0.copy()
    joints = np.array([canonical.INDEX[m.joint] for m in physical.markers])
    rec = Reconstructor(featurizer, prior, physical.as_markerset(offsets), skeleton, cfg)
    # first poses: track the frames with the initial body (warm starts, temporal prior)
    solver = rec.start([skeleton])
    q = torch.stack([solver.step(torch.as_tensor(positions[t][None])).q[0] for t in range(N)])
    c_pos = torch.nan_to_num(torch.as_tensor(positions))
    weight = torch.as_tensor(seen, dtype=torch.float64)
    prior1 = rec.by_history[0][0] if rec.by_history else None
    history = torch.zeros(N, 0, dtype=torch.float64)
    scales = np.ones(len(GROUPS))
    body = skeleton
    rms: list[float] = []

    def residual_mm(body: Skeleton) -> float:
        energy = FrameEnergy(rec, [body] * N)
        with torch.no_grad():
            local = energy.rotations(q)
            pos, glob = rec.fk(q[:, :3], local, energy.offsets)
            mp, _ = rec.marker_layer(pos, glob)
        d = (mp.numpy() - positions)[seen]
        return float(np.sqrt((d**2).sum(-1).mean()) * 1e3)

    rms.append(residual_mm(body))
    from motionprior.gauss_newton import solve_frame

    for _ in range(rounds):
        with torch.no_grad():
            energy = FrameEnergy(rec, [body] * N)
            local = energy.rotations(q)
            _, glob = rec.fk(q[:, :3], local, energy.offsets)
        scales, offsets = _body_step(
            q[:, :3].numpy(),
            glob.numpy(),
            skeleton,
            joints,
            np.nan_to_num(positions),
            seen,
            off0,
            cfg.sigma_p,
            sigma_offset,
            sigma_scale,
            fit_scales,
        )
        body = scaled_skeleton(skeleton, scales)
        rec.marker_layer.offsets.copy_(torch.as_tensor(offsets))
        energy = FrameEnergy(rec, [body] * N)
        res = solve_frame(energy, q, c_pos, None, weight, history, prior1, cfg, max_iter)
        q = _wrap_rotvecs(res.x.detach())
        rms.append(residual_mm(body))
    return Calibration(
        body,
        offsets,
        {g: float(s) for g, s in zip(GROUPS, scales, strict=True)},
        rms,
        N,
        q.numpy(),
    )


def bone_length_errors(calibrated: Skeleton, reference: Skeleton) -> dict[str, float]:
    """Relative bone-length error |L_cal - L_ref| / L_ref per bone (joint name, root and
    zero-length bones left out)."""
    out = {}
    for j, name in enumerate(reference.joint_names[1:], start=1):
        ref = float(np.linalg.norm(reference.offsets[j]))
        if ref > 1e-3:
            cal = float(np.linalg.norm(calibrated.offsets[calibrated.index(name)]))
            out[name] = abs(cal - ref) / ref
    return out
