"""The benchmarks on a CUDA device beside this machine's CPU in the same run: forward kinematics
(31-joint CMU skeleton, batch 4096, float32), an fa EM iteration (K=50, d=5, the bench_priors
windows), batched Gauss-Newton reconstruction (every held-out clip in one batch) and streamed
frames (`StreamingReconstructor.step`). Without a CUDA device it prints why and does nothing
(`make bench-gpu`; `pytest -m cuda` checks the device gives the CPU's answers). Figures are the
best of a few runs (FK, EM) or medians of one pass (streaming); the device is synchronised
before every clock reading."""

from __future__ import annotations

import copy
import dataclasses
import time
import warnings

import numpy as np
import roma
import torch

from bench.bench_fk import BATCH, CLIP
from bench.bench_priors import D_LATENT, REG, K, bench_windows
from bench.common import machine, row
from bench.heldout import batched, held_out, recon_config
from motionprior.data.io import load_motion
from motionprior.data.paths import default_data_root
from motionprior.ops.kinematics import ForwardKinematics
from motionprior.priors import ConvergenceWarning, build_prior
from motionprior.recon.reconstructor import Reconstructor
from motionprior.recon.stream import StreamingReconstructor


def _sync(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


def best(fn, device: str, repeat: int = 5) -> float:
    """Fastest of `repeat` runs of fn after one warm-up, seconds."""
    fn()
    times = []
    for _ in range(repeat):
        _sync(device)
        t = time.perf_counter()
        fn()
        _sync(device)
        times.append(time.perf_counter() - t)
    return min(times)


def fk_rates(device: str) -> tuple[float, float]:
    m = load_motion(default_data_root() / CLIP)
    idx = np.arange(BATCH) % m.num_frames
    fk = ForwardKinematics(m.skeleton).to(device)
    local = torch.as_tensor(m.local_rotations[idx], dtype=torch.float32, device=device)
    root = torch.as_tensor(m.root_positions[idx], dtype=torch.float32, device=device)
    rv = roma.rotmat_to_rotvec(local).requires_grad_(True)

    def fwd_bwd():
        pos, rot = fk(root, roma.rotvec_to_rotmat(rv))
        (pos.square().sum() + rot.sum()).backward()

    return BATCH / best(lambda: fk(root, local), device), BATCH / best(fwd_bwd, device)


def em_seconds(X: torch.Tensor, precision: str) -> float:
    """Median seconds per fa EM iteration (gaps between on_iteration calls, synchronised)."""
    stamps: list[float] = []

    def stamp(it: int, value: float) -> None:
        _sync(X.device.type)
        stamps.append(time.perf_counter())

    prior = build_prior(
        "fa",
        n_components=K,
        latent_dim=D_LATENT,
        reg_covar=REG,
        tol=0.0,
        max_iter=4,
        precision=precision,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        prior.fit(X, on_iteration=stamp)
    return float(np.median(np.diff(stamps)))


def main() -> None:
    if not torch.cuda.is_available():
        print("  skipped: no CUDA device (torch.cuda.is_available() is False)")
        return
    print(f"  device: {torch.cuda.get_device_name()}; CPU: {torch.get_num_threads()} threads")
    cpu_fk, gpu_fk = fk_rates("cpu"), fk_rates("cuda")
    print(row("FK forward, float32, batch 4096", gpu_fk[0], cpu_fk[0], "poses/s", "CPU"))
    print(row("FK forward+backward from rotvecs", gpu_fk[1], cpu_fk[1], "poses/s", "CPU"))

    X, what = bench_windows()
    print(f"  EM data: {what}")
    for precision in ("mixed", "float64"):
        cpu, gpu = em_seconds(X, precision), em_seconds(X.cuda(), precision)
        label = f"fa EM iteration K={K} d={D_LATENT}, {precision}"
        print(row(label, 1e3 * gpu, 1e3 * cpu, "ms/it", "CPU"))

    h = held_out()
    cfg = recon_config("gn")
    recs = {
        dev: Reconstructor(
            h.featurizer,
            copy.deepcopy(h.prior),
            h.markerset,
            h.clips[0].skeleton,
            dataclasses.replace(cfg, device=dev),
        )
        for dev in ("cpu", "cuda")
    }
    fps = {dev: batched(h, rec).fps for dev, rec in recs.items()}
    label = f"GN batched, {len(h.clips)} clips, cold frames included"
    print(row(label, fps["cuda"], fps["cpu"], "frames/s", "CPU"))
    lat = {}
    for dev, rec in recs.items():
        pos, rot = h.markers[0]
        stream = StreamingReconstructor(rec, h.clips[0].skeleton)
        lat[dev] = np.median([stream.step(pos[t], rot[t]).latency_s for t in range(len(pos))][1:])
    label = f"stream GN step, median of {len(h.markers[0][0]) - 1} warm frames"
    print(row(label, 1e3 * lat["cuda"], 1e3 * lat["cpu"], "ms", "CPU"))


if __name__ == "__main__":
    print(f"machine: {machine()}")
    main()
