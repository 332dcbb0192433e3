"""The reconstruction benchmarks' shared set-up: the tables' prior and held-out walking clips.

The prior is the one the paper tables fit (conf/prior/fa.yaml: fa, K=50, d=5, its reg_covar,
tol, max_iter, seed), on windows made as the tables make them (conf/data/walking.yaml: fps,
train_stride, max_windows; the window m of conf/recon/gn.yaml), through the same cache
(motionprior.evaluation.prior_cache.fit_or_load under runs/cache/priors). It is fitted on the
walking clips of every take except the benchmark clips' takes: a CMU trial stored twice (02_01
as .amc and .bvh) is one take, so neither copy trains a prior that is timed on the other.

The benchmark clips are `n_clips` walking clips of distinct takes, at least FRAMES (240) frames
long at the tables' rate, picked round robin over the rigs, each cropped to its first `frames`
frames (equal lengths: a batch has no padding frames).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch
import yaml

from motionprior.data import canonical
from motionprior.data.cache import load_canonical
from motionprior.data.catalog import Catalog, Clip
from motionprior.data.motion import Motion
from motionprior.data.paths import config_dir, default_data_root
from motionprior.evaluation.prior_cache import fit_or_load
from motionprior.features import PoseFeaturizer
from motionprior.recon.markers import Markerset, load_markerset, synthesize_markers
from motionprior.recon.reconstructor import (
    ReconConfig,
    Reconstruction,
    Reconstructor,
    sequences_from_markers,
)

REPO = Path(__file__).resolve().parents[1]
CACHE = REPO / "runs" / "cache"  # conf/paths/default.yaml's cache, from the repository root
PAPER_MS, PAPER_FPS = 23.0, 42.0  # paper sec. 5.1: 0.023 s latency, 42 fps (i7 2.2 GHz)
N_CLIPS, FRAMES = 16, 240  # 16 held-out takes x 2 s at 120 Hz


def conf(group: str, name: str) -> dict:
    """conf/<group>/<name>.yaml as a dict (these files hold plain values, no interpolation in
    the keys used here)."""
    return yaml.safe_load((config_dir() / group / f"{name}.yaml").read_text())


def recon_config(name: str) -> ReconConfig:
    """What `recon=<name>` selects (gn: the tables' solver, experiment=paper; lbfgs: the
    default). Both files set the same energy (sigmas, window, weight), only the solver differs."""
    return ReconConfig(**conf("recon", name))


@dataclass
class HeldOut:
    featurizer: PoseFeaturizer
    prior: torch.nn.Module
    markerset: Markerset
    clips: list[Motion]  # the benchmark clips, cropped to `frames`
    markers: list[tuple[np.ndarray, np.ndarray]]  # sparse6 (positions, orientations) per clip
    info: dict  # the prior's fit info (train clips, windows, ...) and the settings

    def reconstructor(self, solver: str) -> Reconstructor:
        cfg = recon_config(solver)
        return Reconstructor(
            self.featurizer, self.prior, self.markerset, self.clips[0].skeleton, cfg
        )

    def describe(self) -> str:
        i = self.info
        return (
            f"prior: fa K={i['K']} d={i['d']} reg_covar={i['reg_covar']:g} (conf/prior/fa.yaml), "
            f"fitted on {i['train_windows']:,} windows (fps {i['fps']}, stride {i['stride']}, "
            f"cap {i['max_windows']:,}, m={i['window']}) of {i['train_clips']} walking clips "
            f"({i['train_takes']} takes); held out: {len(self.clips)} clips of "
            f"{len(self.clips)} other takes x {self.clips[0].num_frames} frames "
            f"({', '.join(sorted(i['rigs']))}) and {len(i['twins'])} more file(s) of those "
            f"takes ({', '.join(k.split('/')[-1] for k in i['twins']) or '-'}); sparse6 markers"
        )


def pick_clips(
    cat: Catalog, motions: dict[str, Motion], n: int, frames: int, seed: int = 0
) -> list[Clip]:
    """n clips of distinct takes with >= frames frames, round robin over rigs (small rigs get a
    clip too), in a seeded random order within each rig."""
    rng = np.random.default_rng(seed)
    by_rig: dict[str, list[Clip]] = {}
    for c in cat.select(category="walking").clips:
        if motions[c.key].num_frames >= frames:
            by_rig.setdefault(c.skeleton, []).append(c)
    for group in by_rig.values():
        rng.shuffle(group)
    picked: list[Clip] = []
    takes: set[str] = set()
    while len(picked) < n and any(by_rig.values()):
        for rig in sorted(by_rig):
            group = by_rig[rig]
            while group and len(picked) < n:
                c = group.pop()
                if c.take_id not in takes:  # one clip per take
                    picked.append(c)
                    takes.add(c.take_id)
                    break
    if len(picked) < n:
        raise ValueError(f"only {len(picked)} walking takes have >= {frames} frames, need {n}")
    return picked


@lru_cache(maxsize=2)
def held_out(n_clips: int = N_CLIPS, frames: int = FRAMES) -> HeldOut:
    cat = Catalog.read(default_data_root())
    data, prior_cfg = conf("data", "walking"), conf("prior", "fa")
    fps = data["fps"]
    data_cfg = {  # as motionprior.evaluation.job.data_config builds it (eval.seed = 0)
        "fps": fps,
        "window": conf("recon", "gn")["window"],
        "stride": data["train_stride"],
        "max_windows": data["max_windows"],
        "seed": 0,
    }

    def load(clips):
        return load_canonical(cat, clips, fps, CACHE / "motions", progress=False)

    walking = cat.select(category="walking").clips
    motions = dict(zip((c.key for c in walking), load(walking), strict=True))
    # eligibility does not depend on a shorter --frames: a reduced run times the same clips
    test = pick_clips(cat, motions, n_clips, max(frames, FRAMES))
    held = {c.take_id for c in test}
    timed = {c.key for c in test}
    train_or_twin = [c for c in walking if c.key not in timed]
    train = [c for c in train_or_twin if c.take_id not in held]
    assert not {c.take_id for c in train} & held  # no take is both trained on and timed
    # the tables' layout: every canonical joint (fitted on no clip)
    layout = PoseFeaturizer.full(len(canonical.JOINTS))
    prior, feat, fit = fit_or_load(
        prior_cfg, train, load, data_cfg, CACHE / "priors", featurizer=layout
    )
    ms = load_markerset("sparse6")
    clips = [motions[c.key].slice(0, frames) for c in test]
    info = {
        **fit,
        **data_cfg,
        "K": prior_cfg["n_components"],
        "d": prior_cfg["latent_dim"],
        "reg_covar": prior_cfg["reg_covar"],
        "train_takes": len({c.take_id for c in train}),
        # clips left out of training only because they share a take with a benchmark clip
        "twins": [c.path for c in train_or_twin if c.take_id in held],
        "test_keys": [c.key for c in test],
        "rigs": {c.skeleton for c in test},
    }
    markers = [synthesize_markers(m, ms) for m in clips]
    return HeldOut(feat, prior, ms, clips, markers, info)


def one_sequence(h: HeldOut, b: int, frames: int | None = None):
    pos, rot = h.markers[b]
    return sequences_from_markers([h.clips[b].skeleton], [pos[:frames]], [rot[:frames]])


def all_sequences(h: HeldOut):
    pos, rot = zip(*h.markers, strict=True)
    return sequences_from_markers([m.skeleton for m in h.clips], list(pos), list(rot))


@dataclass
class SinglePass:
    """Every held-out clip reconstructed once, one sequence at a time (no repeats, no best-of).
    warm_ms: (n_clips * (frames - 1),) frame latencies after each clip's first frame;
    cold_ms: (n_clips,) each clip's first frame (multi-start, longer budget)."""

    warm_ms: np.ndarray
    cold_ms: np.ndarray
    outs: list[Reconstruction]

    @property
    def fps(self) -> float:
        """Frames per second over the whole pass, cold frames included."""
        return (self.warm_ms.size + self.cold_ms.size) / (
            1e-3 * (self.warm_ms.sum() + self.cold_ms.sum())
        )


def single_pass(h: HeldOut, rec: Reconstructor) -> SinglePass:
    rec.reconstruct(one_sequence(h, 0, 10))  # warm-up (allocations, first calls): not measured
    outs = [rec.reconstruct(one_sequence(h, b)) for b in range(len(h.clips))]
    warm = np.concatenate([o.frame_seconds[1:] for o in outs]) * 1e3
    cold = np.array([o.frame_seconds[0] for o in outs]) * 1e3
    return SinglePass(warm, cold, outs)


@dataclass
class Batched:
    """All held-out clips in one batch (B distinct clips, equal lengths: no padding frames)."""

    out: Reconstruction

    @property
    def fps(self) -> float:
        """Frames per second over the whole batch, its cold first frame included."""
        return self.out.iterations.numel() / float(self.out.frame_seconds.sum())

    @property
    def warm_fps(self) -> float:
        """Frames per second after the batch's first (cold) frame."""
        B, T = self.out.iterations.shape
        return B * (T - 1) / float(self.out.frame_seconds[1:].sum())


def batched(h: HeldOut, rec: Reconstructor) -> Batched:
    return Batched(rec.reconstruct(all_sequences(h)))


def pct(x: np.ndarray) -> dict[str, float]:
    return {
        "median": float(np.median(x)),
        "p95": float(np.percentile(x, 95)),
        "max": float(np.max(x)),
    }


def size_args(doc: str | None) -> dict:
    """--clips / --frames of a module run alone (`python -m bench.bench_recon --frames 60`)."""
    p = argparse.ArgumentParser(description=(doc or "").splitlines()[0])
    p.add_argument("--clips", type=int, default=N_CLIPS, help="held-out clips (default 16)")
    p.add_argument("--frames", type=int, default=FRAMES, help="frames per clip at 120 Hz")
    a = p.parse_args()
    return {"n_clips": a.clips, "frames": a.frames}
