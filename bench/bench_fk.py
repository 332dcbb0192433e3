"""FK throughput: 31-joint CMU skeleton, batch 4096, torch (forward, forward+backward) beside a
straightforward per-joint numpy loop on the same poses. Each figure is the best of its runs
(as Python's timeit advises: slower runs measure other jobs on the cores, not the code)."""

from __future__ import annotations

import numpy as np
import roma
import torch

from bench.bench_priors import best_time
from bench.common import row
from motionprior.data.io import load_motion
from motionprior.data.paths import default_data_root
from motionprior.ops.kinematics import ForwardKinematics

CLIP = "cyun9601__CMU-MOCAP-Data/data/CMU/asfamc/subjects/01/01_01.amc"  # 2751 frames, 31 joints
BATCH = 4096


def numpy_fk(parents, offsets, root, local):
    """The obvious loop: one joint at a time, vectorised over the batch."""
    glob = np.empty_like(local)
    pos = np.empty(local.shape[:-1])
    for j, p in enumerate(parents):
        if p < 0:
            glob[:, j], pos[:, j] = local[:, j], root
        else:
            glob[:, j] = glob[:, p] @ local[:, j]
            pos[:, j] = pos[:, p] + glob[:, p] @ offsets[j]
    return pos, glob


def main() -> None:
    m = load_motion(default_data_root() / CLIP)
    idx = np.arange(BATCH) % m.num_frames
    local64, root64 = m.local_rotations[idx], m.root_positions[idx]
    fk = ForwardKinematics(m.skeleton)
    print(
        f"  {m.skeleton.num_joints}-joint CMU skeleton, batch {BATCH} poses of CMU 01_01, "
        f"{torch.get_num_threads()} threads"
    )
    t_np = best_time(lambda: numpy_fk(m.skeleton.parents, m.skeleton.offsets, root64, local64))
    for dtype in (torch.float32, torch.float64):
        local = torch.as_tensor(local64, dtype=dtype)
        root = torch.as_tensor(root64, dtype=dtype)
        t_fwd = best_time(lambda: fk(root, local), repeat=20)  # noqa: B023
        rv = roma.rotmat_to_rotvec(local).requires_grad_(True)

        def fwd_bwd():
            pos, rot = fk(root, roma.rotvec_to_rotmat(rv))  # noqa: B023
            (pos.square().sum() + rot.sum()).backward()

        t_fb = best_time(fwd_bwd, repeat=10)
        name = str(dtype).split(".")[-1]
        label = f"forward, {name}, best of 20 (numpy: of 3)"
        print(row(label, BATCH / t_fwd, BATCH / t_np, "poses/s", "numpy loop"))
        label = f"forward+backward from rotvecs, {name}, best of 10"
        print(row(label, BATCH / t_fb, None, "poses/s"))
    print("  targets (issue 14, float32, 2 threads): >= 1,000,000 poses/s forward, >= 250,000")
    print("  forward+backward")


if __name__ == "__main__":
    from bench.common import machine

    print(f"machine: {machine()}")
    main()
