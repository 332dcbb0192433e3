"""Subject calibration: bone lengths and marker offsets from the first frames of a take.

As production marker solvers do (calibrate proportions and marker offsets on a window of
frames, then track): on N calibration frames of a physical-marker recording, minimise

    sum_t [ sum_m w_tm |p_m(q_t; z, o) - c_tm|^2 / 2 sigma_p^2  -  lambda log p(x(q_t)) ]
      + |z - z^0|^2 / 2 sigma_z^2  +  sum_m |o_m - o_m^0|^2 / 2 sigma_o^2

over the N poses q_t, the body z and every marker's offset o_m in its joint's frame (o^0: the
marker set's guess). By default z is one length scale per limb bone and per symmetric group
of the other bones (`GROUPS`; directions stay the initial body's, i.e. the canonical T-pose
axes, so joint rotations keep their meaning); `groups=None` makes z every bone's offset
vector. The initial body is the template scaled to the markers; the priors keep at it what the
markers cannot see (a toe bone with no marker beyond the ankle, how the spine's length splits
between its joints). lambda (`prior_weight`, 0.01) keeps the pose prior from pulling the body.

With the joint rotations fixed, a marker's position is linear in the body,
p_tm = root_t + sum_{k on m's chain} G_t,parent(k) b_k + G_t,j(m) o_m, so

1. a few warm-up rounds alternate a pose step (the N frames' independent MAP problems,
   body fixed, solved together by the batched Gauss-Newton of `gauss_newton.solve_frame`;
   the prior, the marginal over one pose, regularises them) and an exact body step (one
   linear least-squares solve, poses fixed);
2. then Levenberg-Marquardt on everything at once (`_joint_gn`): the Gauss-Newton matrix
   is block-arrow (one block per frame, the body block, their couplings); the frames are
   eliminated by a Schur complement (one batched Cholesky), so a joint step costs about one
   batched frame solve. Block alternation alone crawls along the directions that couple the
   blocks (a marker offset against a bone); the joint steps do not.

The first poses come from tracking the N frames with the initial body.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from motionprior.data import canonical
from motionprior.data.skeleton import Skeleton
from motionprior.features import PoseFeaturizer
from motionprior.priors.conditionals import frame_prior
from motionprior.recon.config import ReconConfig
from motionprior.recon.energy import FrameEnergy
from motionprior.recon.physical_markers import PhysicalMarkerset
from motionprior.recon.reconstructor import Reconstructor, _wrap_rotvecs
from motionprior.recon.solvers.gauss_newton import _curvature, _evaluate, _Problems, solve_frame

#: the body's unknowns by default: one length scale per group of bones (directions stay the
#: initial body's, the canonical T-pose axes, so joint rotations keep their meaning): each
#: limb bone on its own (markers on both ends), symmetric groups for what the markers see less
GROUPS: dict[str, tuple[str, ...]] = {
    "hips": ("l_hip", "r_hip"),
    "l_thigh": ("l_knee",),
    "r_thigh": ("r_knee",),
    "l_shank": ("l_ankle",),
    "r_shank": ("r_ankle",),
    "foot": ("l_toe", "r_toe"),
    "spine": ("spine", "spine1", "spine2", "neck", "l_collar", "r_collar"),
    "head": ("head",),
    "shoulder": ("l_shoulder", "r_shoulder"),
    "l_upper_arm": ("l_elbow",),
    "r_upper_arm": ("r_elbow",),
    "l_forearm": ("l_wrist",),
    "r_forearm": ("r_wrist",),
}


#: bones that may be calibrated as free offset vectors (length and direction) with `free=`:
#: it fits the markers as well, but a bone off its canonical axis changes what the joint
#: rotations mean (the experiment's rotation errors grow several-fold), so none by default
FREE_BONES = (
    "l_knee",
    "r_knee",
    "l_ankle",
    "r_ankle",
    "l_elbow",
    "r_elbow",
    "l_wrist",
    "r_wrist",
)


@dataclass
class Calibration:
    """A calibrated subject.

    skeleton: the canonical body with the calibrated bones.
    offsets:  (M, 3) marker offsets in their joints' frames, metres (the set's label order).
    scales:   group -> summed bone length over the initial body's (GROUPS).
    rms_mm:   the RMS marker residual (mm) over the calibration frames: tracked with the
              initial body, after each warm-up round, after the joint steps.
    frames:   number of calibration frames.
    poses:    (N, n_q) the calibration frames' solved unknowns.
    """

    skeleton: Skeleton
    offsets: np.ndarray
    scales: dict[str, float]
    rms_mm: list[float]
    frames: int
    poses: np.ndarray

    @property
    def converged(self) -> bool:
        """Whether the final residual is within `CONVERGED_MM` (skin markers with mm noise
        calibrate to a few mm; tens of mm means the placements did not match the set)."""
        return self.rms_mm[-1] <= CONVERGED_MM

    def as_dict(self, labels: list[str] | None = None) -> dict:
        """JSON-ready summary: bone lengths (m), group scales, offsets (m), residuals (mm)."""
        names = self.skeleton.joint_names
        offsets = self.offsets.tolist()
        return {
            "kind": "skin markers",
            "frames": self.frames,
            "converged": self.converged,
            "bone_lengths_m": {
                n: float(np.linalg.norm(self.skeleton.offsets[j])) for j, n in enumerate(names) if j
            },
            "scales": self.scales,
            "offsets_m": dict(zip(labels, offsets, strict=True)) if labels else offsets,
            "rms_mm": self.rms_mm,
        }


#: a calibration whose final marker residual (RMS, mm) is above this did not converge
CONVERGED_MM = 15.0


def skeleton_with_bones(base: Skeleton, bones: np.ndarray) -> Skeleton:
    """`base` with bone offsets (J - 1, 3) (joints 1..J-1); end sites scaled with their bone."""
    offsets = base.offsets.copy()
    offsets[1:] = bones
    ends = {}
    for k, v in base.end_sites.items():
        n0 = np.linalg.norm(base.offsets[k])
        ends[k] = v * (np.linalg.norm(offsets[k]) / n0 if n0 > 1e-6 else 1.0)
    return Skeleton(
        list(base.joint_names), list(base.parents), offsets, list(base.channels), ends, base.name
    )


def group_scales(body: Skeleton, base: Skeleton) -> dict[str, float]:
    """group -> summed bone length of `body` over `base`'s."""
    out = {}
    for g, names in GROUPS.items():
        idx = [base.index(n) for n in names]
        n0 = np.linalg.norm(base.offsets[idx], axis=1).sum()
        out[g] = float(np.linalg.norm(body.offsets[idx], axis=1).sum() / n0) if n0 > 1e-6 else 1.0
    return out


def _chains(base: Skeleton, joints: np.ndarray) -> np.ndarray:
    """(M, J - 1) bool: bone k (joint k + 1) lies on marker m's chain from the root."""
    out = np.zeros((len(joints), base.num_joints - 1), dtype=bool)
    for m, j in enumerate(joints):
        while j > 0:
            out[m, j - 1] = True
            j = base.parents[j]
    return out


def _body_jacobian(
    glob: torch.Tensor, base: Skeleton, joints: np.ndarray, basis: torch.Tensor
) -> torch.Tensor:
    """(N, M, 3, n_z + 3 M) d p_tm / d (body parameters z, offsets) from global rotations
    (N, J, 3, 3): G_t,parent(k) for the bones on the marker's chain (times d bones / d z =
    `basis`, (3 (J - 1), n_z)), G_t,j(m) for its own offset."""
    N, J, M = glob.shape[0], base.num_joints, len(joints)
    nb = 3 * (J - 1)
    chain = torch.as_tensor(_chains(base, joints), dtype=glob.dtype)  # (M, J-1)
    par = glob[:, base.parents[1:]]  # (N, J-1, 3, 3)
    nz = basis.shape[1]
    jac = glob.new_zeros(N, M, 3, nz + 3 * M)
    jb = torch.einsum("nkab,mk->nmakb", par, chain).reshape(N, M, 3, nb)
    jac[..., :nz] = jb @ basis
    do = glob[:, torch.as_tensor(joints)]  # (N, M, 3, 3)
    for m in range(M):
        jac[:, m, :, nz + 3 * m : nz + 3 * m + 3] = do[:, m]
    return jac


def body_basis(
    base: Skeleton, groups: dict[str, tuple[str, ...]] | None, free: tuple[str, ...] = ()
) -> tuple[torch.Tensor, torch.Tensor]:
    """bones (3 (J - 1),) = basis (3 (J - 1), n_z) @ z, and which z are scales (n_z,) bool.

    groups None: z is every bone's offset vector (identity). Else z is one length scale per
    group (multiplying the base bones of its joints), then the offset vectors of the `free`
    joints (taken out of their groups). Bones in neither stay as they are."""
    nb = 3 * (base.num_joints - 1)
    if groups is None:
        return torch.eye(nb, dtype=torch.float64), torch.zeros(nb, dtype=torch.bool)
    groups = {g: [n for n in js if n not in free] for g, js in groups.items()}
    groups = {g: js for g, js in groups.items() if js}
    basis = torch.zeros(nb, len(groups) + 3 * len(free), dtype=torch.float64)
    for g, names in enumerate(groups.values()):
        for n in names:
            k = base.index(n) - 1
            basis[3 * k : 3 * k + 3, g] = torch.as_tensor(base.offsets[k + 1])
    for i, n in enumerate(free):
        k = base.index(n) - 1
        c = len(groups) + 3 * i
        basis[3 * k : 3 * k + 3, c : c + 3] = torch.eye(3, dtype=torch.float64)
    is_scale = torch.zeros(basis.shape[1], dtype=torch.bool)
    is_scale[: len(groups)] = True
    return basis, is_scale


def _body_step(
    root: torch.Tensor,
    glob: torch.Tensor,
    base: Skeleton,
    joints: np.ndarray,
    basis: torch.Tensor,
    c_pos: torch.Tensor,
    weight: torch.Tensor,
    prior_mean: torch.Tensor,
    prior_sd: torch.Tensor,
    sigma_p: float,
) -> torch.Tensor:
    """The body (bones, offsets flattened) minimising the energy with the poses fixed: one
    weighted linear least-squares solve. root (N, 3), glob (N, J, 3, 3), c_pos (N, M, 3),
    weight (N, M), prior_mean / prior_sd (n_b,)."""
    N, M = c_pos.shape[:2]
    jac = _body_jacobian(glob, base, joints, basis)  # (N, M, 3, n_b)
    sw = (weight.sqrt() / sigma_p)[..., None, None]
    a = (jac * sw).reshape(N * M * 3, -1)
    b = ((c_pos - root[:, None]) * sw[..., 0]).reshape(-1)
    reg = torch.diag(1.0 / prior_sd)
    a = torch.cat([a, reg])
    b = torch.cat([b, prior_mean / prior_sd])
    return _lstsq(a, b[:, None])[:, 0]


def _lstsq(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """argmin |a x - b| (minimum norm) for a (n, k), b (n, r), by the SVD driver (gelsd).
    Not torch.linalg.lstsq's default CPU driver (gelsy): it gives different last bits on
    identical inputs from one call to the next, which the calibration's accept / reject steps
    amplify into different bodies (tests/test_reproducible.py)."""
    return torch.linalg.lstsq(a, b, driver="gelsd").solution


def calibrate(
    positions: np.ndarray,
    physical: PhysicalMarkerset,
    featurizer: PoseFeaturizer,
    prior: torch.nn.Module | None,
    skeleton: Skeleton,
    config: ReconConfig,
    *,
    rounds: int = 4,
    joint_iter: int = 20,
    fit_bones: bool = True,
    groups: dict[str, tuple[str, ...]] | None = GROUPS,
    free: tuple[str, ...] = (),
    sigma_offset: float = 0.002,
    sigma_scale: float = 0.1,
    sigma_bone: float = 0.03,
    prior_weight: float = 0.01,
    max_iter: int = 10,
) -> Calibration:
    """Calibrate the body and marker offsets on (N, M, 3) positions of `physical`'s labels
    (metres, Y up, NaN missing), starting from `skeleton` (canonical) and the set's offsets.

    config: the solver settings (sigma_p, prior weight, ...; gn for the pose steps). rounds:
    warm-up alternations; joint_iter: then joint Levenberg-Marquardt iterations. sigma_offset:
    prior sd (metres, per coordinate) of the offsets around the set's guess. It is tight on
    purpose: a cluster of markers can turn about its joint while the joint turns back (the
    markers do not see it), and only this prior holds the offsets' orientation; with 1 cm the
    experiment's joint rotations came out worse (22 vs 14 deg; with the markers placed 1 cm
    off the guess, 21 vs 16: docs/experiments/calibration.py --placement-sd 0.01).
    fit_bones=False keeps `skeleton` (a known body) and fits the offsets only. groups, free:
    the body's unknowns -- one length scale per group of bones (sd sigma_scale), and the offset
    vectors of the `free` bones (sd sigma_bone, metres); groups None: every bone's offset
    vector. The default: a length scale per limb bone and per symmetric group of the rest
    (`GROUPS`), no free vectors. prior_weight:
    the pose prior's weight here (41 markers pin the poses; a full-weight prior, fitted on
    other people, pulls them towards its poses and the body absorbs the pull: on the
    experiment's walks weight 1 left the limb bones ~6% off, 0.01 ~2%)."""
    if positions.ndim != 3 or positions.shape[1:] != (len(physical), 3):
        raise ValueError(f"positions must be (N, {len(physical)}, 3), got {positions.shape}")
    seen = np.isfinite(positions).all(-1)
    if seen.sum() < 3 * len(physical):
        raise ValueError("too few marker samples to calibrate on")
    N, M = positions.shape[:2]
    J = skeleton.num_joints
    cfg = ReconConfig(**{**config.__dict__, "solver": "gn", "prior_weight": prior_weight})
    off0 = physical.offsets
    joints = np.array([canonical.INDEX[m.joint] for m in physical.markers])
    rec = Reconstructor(featurizer, prior, physical.as_markerset(off0), skeleton, cfg)
    # first poses: track the frames with the initial body (warm starts, temporal prior)
    solver = rec.start([skeleton])
    q = torch.stack([solver.step(torch.as_tensor(positions[t][None])).q[0] for t in range(N)])
    c_pos = torch.nan_to_num(torch.as_tensor(positions))
    weight = torch.as_tensor(seen, dtype=torch.float64)
    prior1 = rec.by_history[0][0] if rec.by_history else None
    history = torch.zeros(N, 0, dtype=torch.float64)
    basis, is_scale = body_basis(skeleton, groups, free if groups is not None else ())
    nb = basis.shape[1]
    b0 = torch.as_tensor(skeleton.offsets[1:], dtype=torch.float64).reshape(-1)
    z0 = torch.where(is_scale, 1.0, _lstsq(basis, b0[:, None])[:, 0])
    mean = torch.cat([z0, torch.as_tensor(off0).reshape(-1)])
    sd_z = torch.where(is_scale, sigma_scale, sigma_bone) if fit_bones else torch.full((nb,), 1e-7)
    sd = torch.cat([sd_z, torch.full((3 * M,), sigma_offset)]).to(torch.float64)
    x = mean.clone()
    fixed = torch.as_tensor(skeleton.offsets[1:]).reshape(-1) - basis @ z0  # bones in no group

    def bones(x: torch.Tensor) -> np.ndarray:
        return (basis @ x[:nb] + fixed).reshape(J - 1, 3).numpy()

    def apply(x: torch.Tensor) -> Skeleton:
        rec.marker_layer.offsets.copy_(x[nb:].reshape(M, 3))
        return skeleton_with_bones(skeleton, bones(x))

    def residual_mm(q: torch.Tensor, body: Skeleton) -> float:
        energy = FrameEnergy(rec, [body] * N)
        with torch.no_grad():
            pos, glob = rec.fk(q[:, :3], energy.rotations(q), energy.offsets)
            mp, _ = rec.marker_layer(pos, glob)
        d = (mp.numpy() - positions)[seen]
        return float(np.sqrt((d**2).sum(-1).mean()) * 1e3)

    body = apply(x)
    rms = [residual_mm(q, body)]
    for _ in range(rounds):
        with torch.no_grad():
            energy = FrameEnergy(rec, [body] * N)
            _, glob = rec.fk(q[:, :3], energy.rotations(q), energy.offsets)
        x = _body_step(
            q[:, :3], glob, skeleton, joints, basis, c_pos, weight, mean, sd, cfg.sigma_p
        )
        body = apply(x)
        energy = FrameEnergy(rec, [body] * N)
        res = solve_frame(energy, q, c_pos, None, weight, history, prior1, cfg, max_iter)
        q = _wrap_rotvecs(res.x.detach())
        rms.append(residual_mm(q, body))
    if joint_iter > 0:
        q, x = _joint_gn(
            rec, q, x, apply, skeleton, joints, basis, c_pos, weight, prior1, mean, sd, joint_iter
        )
        body = apply(x)
        rms.append(residual_mm(q, body))
    return Calibration(
        body, x[nb:].reshape(M, 3).numpy(), group_scales(body, skeleton), rms, N, q.numpy()
    )


@torch.no_grad()
def _joint_gn(
    rec: Reconstructor,
    q: torch.Tensor,
    x: torch.Tensor,
    apply,
    base: Skeleton,
    joints: np.ndarray,
    basis: torch.Tensor,
    c_pos: torch.Tensor,
    weight: torch.Tensor,
    prior: torch.nn.Module | None,
    mean: torch.Tensor,
    sd: torch.Tensor,
    iterations: int,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Levenberg-Marquardt on the whole calibration energy, poses q (N, n_q) and body x
    (body parameters, offsets) together; steps are accepted where the energy decreases.
    apply(x) sets the marker offsets and returns the skeleton of x."""
    cfg = rec.config
    N, n_q = q.shape
    fp = None if prior is None else frame_prior(prior, q.new_zeros(N, 0), n_q - 3)

    def state(q: torch.Tensor, x: torch.Tensor):
        energy = FrameEnergy(rec, [apply(x)] * N)
        p = _Problems(c_pos, None, weight, energy.offsets, fp)
        pt = _evaluate(energy.model, p, q, cfg)
        return energy, p, pt, float(pt.e.sum() + 0.5 * ((x - mean) / sd).square().sum())

    energy, p, pt, e = state(q, x)
    lam, gain = 1e-3, np.inf
    h_reg = 1.0 / sd.square()
    for _ in range(iterations):
        g_q, h_qq, _ = _curvature(energy.model, p, pt, cfg, "mixture")
        m = pt.markers
        j_q = energy.model.jacobian(m, cfg.sigma_p, cfg.sigma_r)  # (N, 3M, n_q)
        _, glob = rec.fk(q[:, :3], energy.model.local_rotations(m.rots), energy.offsets)
        j_b = _body_jacobian(glob, base, joints, basis) * (m.sw / cfg.sigma_p)[..., None]
        j_b = j_b.flatten(1, 2)
        h_qb = j_q.transpose(1, 2) @ j_b  # (N, n_q, n_b)
        h_bb = torch.einsum("nri,nrj->ij", j_b, j_b) + torch.diag(h_reg)
        g_b = torch.einsum("nri,nr->i", j_b, m.res) + (x - mean) * h_reg
        accepted = False
        while lam < 1e8:
            a_q = h_qq.clone()
            dq = torch.diagonal(a_q, dim1=1, dim2=2)
            dq += lam * dq.clamp_min(1e-9)
            chol, info = torch.linalg.cholesky_ex(a_q)
            a_b = h_bb.clone()
            db = torch.diagonal(a_b)
            db += lam * db.clamp_min(1e-9)
            if bool((info == 0).all()):
                xq = torch.cholesky_solve(h_qb, chol)  # H_qq^-1 H_qb (N, n_q, n_b)
                yq = torch.cholesky_solve(g_q[..., None], chol)[..., 0]  # H_qq^-1 g_q
                schur = a_b - torch.einsum("nqi,nqj->ij", h_qb, xq)
                d_body = -torch.linalg.solve(schur, g_b - torch.einsum("nqi,nq->i", h_qb, yq))
                d_pose = -(yq + (xq @ d_body[:, None])[..., 0])
                new = state(q + d_pose, x + d_body)
                if np.isfinite(new[3]) and new[3] < e:
                    q, x = q + d_pose, x + d_body
                    gain = e - new[3]
                    energy, p, pt, e = new
                    lam = max(lam / 3, 1e-9)
                    accepted = True
                    break
            lam *= 4
        if not accepted or gain < 1e-7 * abs(e):
            break
    state(q, x)  # leave the marker layer at the accepted body
    return _wrap_rotvecs(q), x


def bone_length_errors(calibrated: Skeleton, reference: Skeleton) -> dict[str, float]:
    """Relative bone-length error |L_cal - L_ref| / L_ref per bone (joint name; the root and
    bones under 1 mm in the reference left out)."""
    out = {}
    for j, name in enumerate(reference.joint_names[1:], start=1):
        ref = float(np.linalg.norm(reference.offsets[j]))
        if ref > 1e-3:
            cal = float(np.linalg.norm(calibrated.offsets[calibrated.index(name)]))
            out[name] = abs(cal - ref) / ref
    return out
