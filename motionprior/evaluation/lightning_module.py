"""Lightning drives the evaluation loop: each test batch is a group of held-out sequences of
one fold, reconstructed together; the epoch end logs per-joint errors, hparams and figures to
TensorBoard."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import lightning as L
import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from motionprior.data.motion import Motion
from motionprior.data.skeleton import Skeleton
from motionprior.evaluation.metrics import SequenceErrors, sequence_errors, summarize
from motionprior.recon.reconstructor import Reconstructor, sequences_from_markers


@dataclass
class TestItem:
    fold: int  # index of the fold's prior in the Reconstructor's list
    reference: Motion  # canonical reference motion
    positions: np.ndarray  # (T, M, 3) marker input, NaN where missing
    rotations: np.ndarray | None  # (T, M, 3, 3)
    skeleton: Skeleton | None = None  # the body the solver is given (None: the reference's own)

    @property
    def body(self) -> Skeleton:
        return self.reference.skeleton if self.skeleton is None else self.skeleton


class TestSequences(Dataset):
    def __init__(self, items: list[TestItem]):
        self.items = items

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> TestItem:
        return self.items[i]


class LengthBatches(Sampler[list[int]]):
    """Batches of up to `batch_size` sequences of similar lengths (less padding), mixing folds:
    each row is solved with its own fold's prior."""

    def __init__(self, items: list[TestItem], batch_size: int):
        idx = sorted(range(len(items)), key=lambda i: -items[i].positions.shape[0])
        self.batches = [idx[s : s + batch_size] for s in range(0, len(idx), batch_size)]

    def __iter__(self) -> Iterator[list[int]]:
        return iter(self.batches)

    def __len__(self) -> int:
        return len(self.batches)


def collate(items: list[TestItem]) -> list[TestItem]:
    return items


class ReconstructionEvaluator(L.LightningModule):
    """Test-only module: reconstructs batches and accumulates SequenceErrors.

    reconstructor:  holds every fold's prior; a batch row uses its item's fold.
    summary_joints: the joints the rotation error averages over.
    free_joints:    those of them no marker sits on.
    """

    def __init__(
        self,
        reconstructor: Reconstructor,
        joint_names: list[str],
        summary_joints: list[int],
        hparams: dict,
        figures: bool = True,
        video: bool = False,
        free_joints: list[int] | None = None,
    ):
        super().__init__()
        self.reconstructor = reconstructor
        self.joint_names = joint_names
        self.summary_joints = summary_joints
        self.free_joints = free_joints
        self.run_hparams = hparams
        self.figures = figures
        self.video = video
        self.errors: list[SequenceErrors] = []
        self.results: list[tuple[TestItem, np.ndarray, np.ndarray]] = []
        self.summary: dict = {}
        self.solver_stats = {"frames": 0, "iterations": 0, "seconds": 0.0}

    def test_step(self, batch: list[TestItem], batch_idx: int) -> None:
        import time

        rec = self.reconstructor
        seq = sequences_from_markers(
            [it.body for it in batch],
            [it.positions for it in batch],
            None if batch[0].rotations is None else [it.rotations for it in batch],
            [it.reference.name for it in batch],
        )
        t0 = time.perf_counter()
        groups = [it.fold for it in batch] if rec.group_priors else None
        with torch.enable_grad():
            out = rec.reconstruct(seq, groups)
        self.solver_stats["seconds"] += time.perf_counter() - t0
        errs = []
        for b, item in enumerate(batch):
            n = item.reference.num_frames
            local = out.local_rotations[b, :n].cpu().numpy()
            root = out.root_positions[b, :n].cpu().numpy()
            e = sequence_errors(item.reference, local, root, item.skeleton)
            errs.append(e)
            self.results.append((item, local, root))
            self.solver_stats["frames"] += n
            self.solver_stats["iterations"] += int(out.iterations[b, :n].sum())
        self.errors += errs
        batch_err = float(np.mean([e.rot_deg[:, self.summary_joints].mean() for e in errs]))
        self.log("batch/err_deg", batch_err, batch_size=len(batch), prog_bar=True)

    def on_test_epoch_end(self) -> None:
        s = summarize(self.errors, self.summary_joints, self.joint_names, self.free_joints)
        s["solver_fps"] = self.solver_stats["frames"] / max(self.solver_stats["seconds"], 1e-9)
        s["job_label"] = f"{self.run_hparams.get('prior')} / {self.run_hparams.get('db')} db"
        s["solver_iterations_per_frame"] = self.solver_stats["iterations"] / max(
            self.solver_stats["frames"], 1
        )
        self.summary = s
        logger = self.logger
        if logger is None:
            return
        tb = logger.experiment
        for name, v in s["per_joint_deg"].items():
            tb.add_scalar(f"err_deg/{name}", v, 0)
        for name, v in s["per_joint_cm"].items():
            tb.add_scalar(f"err_cm/{name}", v, 0)
        headline = {
            k: s[k]
            for k in ("err_deg", "mpjpe_cm", "mpjre_deg", "root_cm", "jerk", "solver_fps")
            if k in s
        }
        for k, v in headline.items():
            tb.add_scalar(f"summary/{k}", v, 0)
        logger.log_hyperparams(
            self.run_hparams, metrics={f"hparams/{k}": v for k, v in headline.items()}
        )
        if self.figures:
            # imported here for speed: matplotlib only in the jobs that draw (the paper's don't)
            from motionprior.evaluation.figures import log_figures

            log_figures(tb, self, video=self.video)
        tb.flush()
