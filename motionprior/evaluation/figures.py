"""Figures an evaluation run attaches to TensorBoard: per-joint error bars, error over time,
the worst frame of reference vs reconstruction, and (eval.video) one animation per fold."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import torch
from tensorboard.compat.proto.summary_pb2 import Summary

from motionprior.data.motion import Motion
from motionprior.ops.kinematics import ForwardKinematics
from motionprior.viz import (
    error_over_time,
    per_joint_error_bars,
    reference_vs_reconstruction,
    render,
)


def _positions(m: Motion) -> np.ndarray:
    p, _ = ForwardKinematics(m.skeleton)(
        torch.as_tensor(m.root_positions), torch.as_tensor(m.local_rotations)
    )
    return p.numpy()


def add_gif(writer, tag: str, path: Path, step: int = 0) -> None:
    """An animated GIF as a TensorBoard image summary (TensorBoard plays it in the Images tab).

    SummaryWriter.add_video would need moviepy<2 (`moviepy.editor`); the image plugin takes the
    GIF bytes as they are.
    """
    from PIL import Image

    with Image.open(path) as im:
        w, h = im.size
    img = Summary.Image(height=h, width=w, colorspace=3, encoded_image_string=path.read_bytes())
    writer._get_file_writer().add_summary(Summary(value=[Summary.Value(tag=tag, image=img)]), step)


def log_figures(writer, module, video: bool = False, video_seconds: float = 4.0) -> None:
    s = module.summary
    names = module.joint_names
    writer.add_figure(
        "errors/per_joint_deg",
        per_joint_error_bars(
            names, {s["job_label"]: np.array([s["per_joint_deg"][n] for n in names])}
        ),
        0,
    )
    writer.add_figure(
        "errors/per_joint_cm",
        per_joint_error_bars(
            names, {s["job_label"]: np.array([s["per_joint_cm"][n] for n in names])}, unit="cm"
        ),
        0,
    )
    # the first clip of every fold: error over time, and its worst frame
    seen = set()
    for (item, local, root), err in zip(module.results, module.errors, strict=True):
        if item.fold in seen:
            continue
        seen.add(item.fold)
        ref = item.reference
        t = np.arange(ref.num_frames) / ref.fps
        per_frame = err.rot_deg[:, module.summary_joints].mean(1)
        writer.add_figure(
            f"errors/over_time/fold{item.fold}",
            error_over_time(
                t,
                {"deg per joint": per_frame, "cm per joint": err.pos_cm.mean(1)},
                unit="",
                title=ref.name.split("/")[-1],
            ),
            0,
        )
        rec = Motion(ref.name, ref.fps, item.body, root, local)
        p_ref, p_rec = _positions(ref), _positions(rec)
        f = int(np.argmax(err.pos_cm.mean(1)))
        markers = item.positions[f] if np.isfinite(item.positions[f]).all() else None
        writer.add_figure(
            f"frames/worst/fold{item.fold}",
            reference_vs_reconstruction(
                p_ref[f],
                p_rec[f],
                ref.skeleton.parents,
                err.pos_cm[f],
                markers,
                joint_names=names,
                title=f"{ref.name.split('/')[-1]} frame {f}",
            ),
            0,
        )
        if video:
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / "clip.gif"
                render(
                    [ref, rec],
                    path,
                    layout="overlay",
                    labels=["reference", "reconstruction"],
                    errors=err.pos_cm,
                    markers=item.positions,
                    max_seconds=video_seconds,
                    fps=15,
                )
                add_gif(writer, f"video/fold{item.fold}", path)
