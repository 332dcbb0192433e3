"""Headless animations of one or more motions: GIF or MP4 files, or frame arrays.

    render([ref, rec], "out.gif", layout="side", labels=["ref", "recon"], errors=err_cm)

Motions are sampled by time at the output rate (default min(fps, 30)), so a 120 fps clip is
drawn every 4th frame. The figure and its artists are built once and only moved per frame;
the camera and limits are computed once over every frame of every motion.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from motionprior.data.files import atomic_path
from motionprior.data.motion import Motion
from motionprior.viz.compare import joint_positions
from motionprior.viz.skeleton_plot import (
    NEUTRAL,
    PALETTE,
    FloorGrid,
    MarkerArtist,
    PoseArtist,
    colorbar_image,
    compute_view,
    error_cmap,
    error_norm,
    facing_direction,
    set_frame_limits,
    setup_axes,
)

LAYOUTS = ("side", "overlay")
MAX_DEFAULT_FPS = 30.0
# top of the position-error colour scale, cm: one default for every animation (reconstruction.gif
# and motionprior-view), so that a colour means the same error in both
ERROR_MAX_CM = 25.0


@dataclass
class RenderInfo:
    """What `render` wrote: path, frame count, frame rate, size in pixels, seconds of motion."""

    path: Path
    frames: int
    fps: float
    width: int
    height: int
    seconds: float


def frame_times(
    motions: Sequence[Motion],
    fps: float | None = None,
    start: float = 0.0,
    max_seconds: float | None = None,
) -> tuple[np.ndarray, float]:
    """(F,) output times in seconds from the clip start, and the output frame rate.

    fps: output rate (default: min(first motion's fps, 30)). The span runs from `start` to the
    end of the longest motion (shorter ones hold their last pose), at most `max_seconds`.
    """
    if fps is None:
        fps = min(float(motions[0].fps), MAX_DEFAULT_FPS)
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    if start < 0:
        raise ValueError(f"start must be >= 0, got {start}")
    end = max(m.duration for m in motions)
    if start >= end:
        raise ValueError(f"start {start:g} s is past the end of the motion(s) ({end:.2f} s)")
    span = end - start
    if max_seconds is not None:
        if not max_seconds > 0:
            raise ValueError(f"max_seconds must be positive, got {max_seconds}")
        span = min(span, max_seconds)
    n = max(1, int(np.floor(span * fps + 1e-6)))
    return start + np.arange(n) / fps, float(fps)


def frame_indices(motion: Motion, times: np.ndarray) -> np.ndarray:
    """(F,) the motion's frame shown at each time (the last one past its end)."""
    return np.minimum(np.floor(times * motion.fps + 1e-6).astype(np.int64), motion.num_frames - 1)


def default_size(n_motions: int, layout: str, colorbar: bool) -> tuple[int, int]:
    """Pixels (w, h): 400 wide per side-by-side panel, 520 for an overlay, +80 for a colour bar."""
    w = 400 * n_motions if layout == "side" else 520
    return (w + (80 if colorbar else 0), 440)


class Scene:
    """A figure with one 3D panel per motion ("side") or one shared panel ("overlay").

    positions: list of (F, J_i, 3) world joint positions sampled at the output frames.
    parents:   list of each motion's parent indices.
    errors:    optional (F, J_1) errors colouring the second motion (NaN: uncoloured).
    markers:   optional (F, M, 3) marker positions, drawn in every panel.
    """

    def __init__(
        self,
        positions: Sequence[np.ndarray],
        parents: Sequence[Sequence[int]],
        *,
        layout: str = "side",
        labels: Sequence[str] | None = None,
        errors: np.ndarray | None = None,
        markers: np.ndarray | None = None,
        times: np.ndarray | None = None,
        size: tuple[int, int] = (800, 440),
        dpi: int = 100,
        follow: bool | None = None,
        forward: np.ndarray | None = None,
        error_label: str = "position error (cm)",
        error_max: float | None = ERROR_MAX_CM,
        title: str | None = None,
    ):
        if layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
        self.positions = [np.asarray(p, dtype=np.float64) for p in positions]
        self.errors = errors
        self.markers = markers
        self.num_frames = self.positions[0].shape[0]
        self.times = np.arange(self.num_frames) if times is None else np.asarray(times)
        n = len(self.positions)
        labels = list(labels) if labels is not None else [f"motion {i + 1}" for i in range(n)]
        extra = [] if markers is None else [markers]
        self.view = compute_view(self.positions, follow=follow, forward=forward, extra_points=extra)

        w, h = size
        self.fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi, facecolor="white")
        self.canvas = FigureCanvasAgg(self.fig)
        self.size = (int(w), int(h))
        cbar_px = 86 if errors is not None else 0
        cbar_frac = cbar_px / w
        top = 1.0 - min(0.12, 34.0 / h)  # room for panel titles
        bottom = min(0.08, 26.0 / h)  # room for the clock
        n_panels = n if layout == "side" else 1
        pw = (1.0 - cbar_frac) / n_panels
        self.axes = []
        for i in range(n_panels):
            ax = self.fig.add_axes((i * pw, bottom, pw, top - bottom), projection="3d")
            setup_axes(ax, self.view)
            self.axes.append(ax)
        self.grids = [FloorGrid(ax, self.view) for ax in self.axes]

        cmap = error_cmap() if errors is not None else None
        norm = error_norm(errors, error_max) if errors is not None else None
        self.poses: list[PoseArtist] = []
        for i in range(n):
            ax = self.axes[i if layout == "side" else 0]
            colored = errors is not None and i == 1
            if errors is not None:
                color = NEUTRAL if i == 0 else PALETTE[i % len(PALETTE)]
            else:
                color = PALETTE[i % len(PALETTE)]
            # in an overlay the reference is a pale ghost under the coloured reconstruction
            alpha = 0.45 if (layout == "overlay" and errors is not None and i == 0) else 1.0
            self.poses.append(
                PoseArtist(
                    ax,
                    parents[i],
                    color=color,
                    cmap=cmap if colored else None,
                    norm=norm if colored else None,
                    label=labels[i],
                    alpha=alpha,
                    linewidth=3.2 if alpha < 1 else 2.6,
                )
            )
        self.marker_artists = [MarkerArtist(ax) for ax in self.axes] if markers is not None else []
        if errors is not None and n > 1:
            # the coloured motion has no single colour: show it mid-scale in the legend
            self.poses[1].handle.set_color(cmap(0.5))
        if layout == "side":
            for i, (ax, label) in enumerate(zip(self.axes, labels, strict=True)):
                c = "black" if errors is not None and i == 1 else self.poses[i].color
                ax.text2D(
                    0.5,
                    1.0,
                    label,
                    transform=ax.transAxes,
                    ha="center",
                    va="bottom",
                    fontsize=11,
                    color=c,
                )
            handles = [m.line for m in self.marker_artists[:1]]
        else:
            handles = [p.handle for p in self.poses] + [m.line for m in self.marker_artists[:1]]
        if handles:
            self.fig.legend(
                handles=handles,
                loc="upper center",
                ncol=len(handles),
                fontsize=9,
                frameon=False,
                bbox_to_anchor=(0.5, 1.0),
            )
        if errors is not None:
            bar = colorbar_image(cmap, norm, error_label, int(0.7 * h), dpi)
            self.fig.figimage(bar, xo=w - cbar_px, yo=int(0.15 * h), origin="upper", zorder=5)
        if title:
            self.fig.suptitle(title, fontsize=11)
        self.clock = self.fig.text(0.01, 0.012, "", fontsize=9, color="#404040")

    def update(self, frame: int) -> None:
        """Move every artist to output frame `frame`."""
        for ax, grid in zip(self.axes, self.grids, strict=True):
            if self.view.follow:
                set_frame_limits(ax, self.view, frame)
                grid.update(frame)
        for i, (pose, pos) in enumerate(zip(self.poses, self.positions, strict=True)):
            err = self.errors[frame] if (self.errors is not None and i == 1) else None
            pose.update(pos[frame], err)
        for m in self.marker_artists:
            m.update(self.markers[frame])
        self.clock.set_text(f"t = {self.times[frame]:.2f} s")

    def draw(self, frame: int) -> np.ndarray:
        """(H, W, 3) uint8 image of output frame `frame`."""
        self.update(frame)
        self.canvas.draw()
        img = np.asarray(self.canvas.buffer_rgba())[..., :3]
        return _fit(img, self.size)

    def frames(self) -> Iterator[np.ndarray]:
        for f in range(self.num_frames):
            yield self.draw(f)


def _fit(img: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Crop or pad (white) to exactly (h, w): figsize * dpi can round a pixel either way."""
    w, h = size
    if img.shape[:2] == (h, w):
        return np.array(img)  # a copy: the canvas buffer is reused by the next draw
    out = np.full((h, w, 3), 255, dtype=np.uint8)
    hh, ww = min(h, img.shape[0]), min(w, img.shape[1])
    out[:hh, :ww] = img[:hh, :ww]
    return out


def _label(motion: Motion, i: int) -> str:
    return os.path.basename(motion.name) if motion.name else f"motion {i + 1}"


def build_scene(
    motions: Sequence[Motion],
    *,
    layout: str = "side",
    labels: Sequence[str] | None = None,
    errors: np.ndarray | None = None,
    markers: np.ndarray | None = None,
    fps: float | None = None,
    start: float = 0.0,
    max_seconds: float | None = None,
    size: tuple[int, int] | None = None,
    dpi: int = 100,
    follow: bool | None = None,
    error_label: str = "position error (cm)",
    error_max: float | None = ERROR_MAX_CM,
    title: str | None = None,
) -> tuple[Scene, float]:
    """Sample the motions at the output times and lay out the figure; returns (scene, fps).

    See `render` for the arguments.
    """
    motions = list(motions)
    if not motions:
        raise ValueError("nothing to render: no motions")
    if labels is not None and len(labels) != len(motions):
        raise ValueError(f"{len(labels)} labels for {len(motions)} motions")
    if errors is not None:
        if len(motions) < 2:
            raise ValueError("errors colour the second motion: give at least two motions")
        errors = np.asarray(errors, dtype=np.float64)
        want = (motions[1].num_frames, motions[1].skeleton.num_joints)
        if errors.shape != want:
            raise ValueError(
                f"errors must be (T, J) = {want} for the second motion, got {errors.shape}"
            )
    if markers is not None:
        markers = np.asarray(markers, dtype=np.float64)
        t0 = motions[0].num_frames
        if markers.ndim != 3 or markers.shape[0] != t0 or markers.shape[2] != 3:
            raise ValueError(
                f"markers must be (T, M, 3) with T = {t0} (the first motion's "
                f"frames), got {markers.shape}"
            )
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")

    times, fps = frame_times(motions, fps, start, max_seconds)
    idx = [frame_indices(m, times) for m in motions]
    positions = [joint_positions(m)[i] for m, i in zip(motions, idx, strict=True)]
    err = None if errors is None else errors[idx[1]]
    mk = None if markers is None else markers[idx[0]]
    forward = facing_direction(motions[0].local_rotations[idx[0], 0])
    if size is None:
        size = default_size(len(motions), layout, errors is not None)
    scene = Scene(
        positions,
        [m.skeleton.parents for m in motions],
        layout=layout,
        labels=labels if labels is not None else [_label(m, i) for i, m in enumerate(motions)],
        errors=err,
        markers=mk,
        times=times,
        size=(int(size[0]), int(size[1])),
        dpi=dpi,
        follow=follow,
        forward=forward,
        error_label=error_label,
        error_max=error_max,
        title=title,
    )
    return scene, fps


def render_frames(motions: Sequence[Motion], **kwargs) -> np.ndarray:
    """(F, H, W, 3) uint8 frames of the animation `render` would write (same keywords).

    For TensorBoard: `writer.add_video(tag, to_video_tensor(frames), fps=...)`.
    """
    scene, _ = build_scene(motions, **kwargs)
    return np.stack(list(scene.frames()))


def to_video_tensor(frames: np.ndarray):
    """(F, H, W, 3) uint8 -> torch (1, F, 3, H, W) uint8, the layout `SummaryWriter.add_video`
    expects (N, T, C, H, W)."""
    import torch

    return torch.from_numpy(np.ascontiguousarray(np.asarray(frames).transpose(0, 3, 1, 2)))[None]


def mp4_available() -> bool:
    """Whether MP4 can be written (the imageio-ffmpeg package ships its own ffmpeg)."""
    return importlib.util.find_spec("imageio_ffmpeg") is not None


def render(
    motions: Sequence[Motion],
    out_path: str | os.PathLike,
    layout: str = "side",
    labels: Sequence[str] | None = None,
    errors: np.ndarray | None = None,
    markers: np.ndarray | None = None,
    fps: float | None = None,
    max_seconds: float | None = None,
    size: tuple[int, int] | None = None,
    dpi: int = 100,
    *,
    start: float = 0.0,
    follow: bool | None = None,
    error_label: str = "position error (cm)",
    error_max: float | None = ERROR_MAX_CM,
    title: str | None = None,
) -> RenderInfo:
    """Write an animation of `motions` to `out_path` (.gif, or .mp4 with imageio-ffmpeg).

    motions:     one or more Motions (any skeletons), drawn from the start together.
    layout:      "side" (a panel each) or "overlay" (one panel, a legend).
    labels:      one per motion (default: the motions' names).
    errors:      (T, J) per-joint errors of the second motion (T, J its frames and joints),
                 colouring its joints on a colour bar from 0 to `error_max` (default
                 ERROR_MAX_CM, 25 cm; None: the 99th percentile, rounded up); NaN leaves a
                 joint grey.
    markers:     (T, M, 3) marker positions in metres, T = the first motion's frames.
    fps:         output rate (default min(first motion's fps, 30)); frames are skipped by time.
    start, max_seconds: the part of the clip to draw, seconds.
    size, dpi:   frame size (w, h) in pixels (default from the layout) and font scale.
    follow:      follow the first motion's root horizontally (None: when it walks away).
    """
    out_path = Path(out_path)
    ext = out_path.suffix.lower()
    if ext not in (".gif", ".mp4"):
        raise ValueError(f"output must be .gif or .mp4, got {out_path.name!r}")
    if ext == ".mp4" and not mp4_available():
        raise RuntimeError(
            "writing MP4 needs the imageio-ffmpeg package (pip install imageio-ffmpeg); "
            "or write a .gif"
        )
    if not out_path.parent.is_dir():
        raise FileNotFoundError(f"output folder {out_path.parent} does not exist")
    scene, fps = build_scene(
        motions,
        layout=layout,
        labels=labels,
        errors=errors,
        markers=markers,
        fps=fps,
        start=start,
        max_seconds=max_seconds,
        size=size,
        dpi=dpi,
        follow=follow,
        error_label=error_label,
        error_max=error_max,
        title=title,
    )
    if ext == ".gif":
        n = _write_gif(scene.frames(), out_path, fps)
    else:
        n = _write_mp4(scene.frames(), out_path, fps)
    return RenderInfo(out_path, n, fps, scene.size[0], scene.size[1], n / fps)


def gif_durations(n: int, fps: float) -> list[int]:
    """Per-frame durations (ms, multiples of 10: GIF stores centiseconds) whose running sum
    tracks i / fps, so 30 fps plays at 30 fps on average instead of 33."""
    ends = np.round(np.arange(1, n + 1) * 100.0 / fps)
    starts = np.concatenate([[0.0], ends[:-1]])
    return [int(max(d, 1) * 10) for d in ends - starts]


def _write_gif(frames: Iterator[np.ndarray], path: Path, fps: float) -> int:
    from PIL import Image

    # Palette images (1 byte a pixel) keep a long clip in memory cheaply until the save.
    images = [
        Image.fromarray(f).quantize(256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
        for f in frames
    ]
    with atomic_path(path) as tmp:  # never leave half a GIF under the real name
        images[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=gif_durations(len(images), fps),
            loop=0,
            disposal=1,
        )
    return len(images)


def _write_mp4(frames: Iterator[np.ndarray], path: Path, fps: float) -> int:
    import imageio.v2 as imageio

    n = 0
    with (
        atomic_path(path, ".mp4") as tmp,
        imageio.get_writer(
            tmp,
            format="FFMPEG",
            mode="I",
            fps=fps,
            codec="libx264",
            quality=7,
            pixelformat="yuv420p",
            macro_block_size=1,
        ) as writer,
    ):
        for f in frames:
            # yuv420p needs even sides: pad odd ones with a white row / column
            h, w = f.shape[:2]
            if h % 2 or w % 2:
                f = np.pad(f, ((0, h % 2), (0, w % 2), (0, 0)), constant_values=255)
            writer.append_data(f)
            n += 1
    return n
