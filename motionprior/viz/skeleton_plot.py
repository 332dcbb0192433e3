"""Drawing skeleton poses on matplotlib 3D axes, with a camera fixed over a whole clip.

World coordinates are the library's: metres, Y up, +Z forward. Matplotlib draws its third
axis vertically, so points are drawn as (z, x, y): a cyclic permutation of the axes, which
is a rotation, not a mirror, so the character's left stays on its left.

The pieces are stateful artists created once and updated per frame (`PoseArtist`,
`MarkerArtist`, `FloorGrid`), so an animation only moves lines instead of rebuilding axes,
and a `View` computed once over every frame of every motion keeps the limits still.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import Colormap, ListedColormap, Normalize, to_rgba
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Line3DCollection

# Reference / neutral colours and a palette for motions drawn without error colouring.
NEUTRAL = "#5a5a5a"
NAN_COLOR = "#c8c8c8"  # joints with no error value (not in the other motion)
PALETTE = ("#3b6fb6", "#e07b39", "#3a9a5b", "#b5477a", "#7d5fb2", "#a68a2c")
MARKER_COLOR = "#12b5c9"


def error_cmap() -> Colormap:
    """'plasma' without its pale-yellow top, which vanishes on a white background."""
    from matplotlib import colormaps

    base = colormaps["plasma"]
    return ListedColormap(base(np.linspace(0.0, 0.86, 256)), name="plasma_dark")


def to_plot(points: np.ndarray) -> np.ndarray:
    """(..., 3) world (x, y, z) -> (..., 3) matplotlib (z, x, y): Y drawn vertical."""
    return np.asarray(points)[..., [2, 0, 1]]


@dataclass
class View:
    """Axis limits and camera shared by every frame (and panel) of an animation.

    center:      (F, 3) world centre of the box at each frame; constant over frames unless
                 the view follows the root horizontally.
    half_extent: (3,) world half-size of the box along x, y, z, metres (the same every frame).
    floor:       world height (y) of the floor grid: the lowest joint over all frames.
    elev, azim:  matplotlib camera angles, degrees (azim is measured in the drawn (z, x) plane).
    follow:      whether `center` tracks the root.
    """

    center: np.ndarray
    half_extent: np.ndarray
    floor: float
    elev: float = 12.0
    azim: float = 55.0
    follow: bool = False

    @property
    def num_frames(self) -> int:
        return self.center.shape[0]

    def limits(self, frame: int = 0) -> np.ndarray:
        """(3, 2) world [min, max] along x, y, z at `frame`."""
        c = self.center[min(frame, self.num_frames - 1)]
        return np.stack([c - self.half_extent, c + self.half_extent], axis=1)


def heading_azim(forward: np.ndarray, side_angle: float = 55.0) -> float:
    """Camera azimuth (deg) looking at a body whose facing is `forward` (3,) world vector.

    side_angle: how far the camera swings from straight in front (0) towards the
    character's left (90 = profile); about 55 shows both the face and the stride.
    """
    theta = np.degrees(np.arctan2(forward[0], forward[2]))  # drawn x is world z, drawn y is x
    return float(theta + side_angle)


def facing_direction(root_rotations: np.ndarray) -> np.ndarray:
    """(3,) mean horizontal facing (+Z of the root frame) of (T, 3, 3) root rotations.

    Falls back to the first frame when the character turns so much that the mean vanishes.
    """
    fwd = np.asarray(root_rotations)[:, :, 2].copy()  # (T, 3) root +Z in the world
    fwd[:, 1] = 0.0
    norms = np.linalg.norm(fwd, axis=1, keepdims=True)
    fwd = np.divide(fwd, norms, out=np.zeros_like(fwd), where=norms > 1e-9)
    mean = fwd.mean(axis=0)
    if np.linalg.norm(mean) < 0.3:
        mean = fwd[0]
    n = np.linalg.norm(mean)
    return mean / n if n > 1e-9 else np.array([0.0, 0.0, 1.0])


def _smooth(track: np.ndarray, window: int) -> np.ndarray:
    """(F, C) moving average over `window` frames, edges padded, so the camera doesn't sway."""
    if window <= 1 or track.shape[0] < 3:
        return track
    window = min(window, track.shape[0])
    pad = window // 2
    padded = np.pad(track, ((pad, window - 1 - pad), (0, 0)), mode="edge")
    kernel = np.ones(window) / window
    cols = [np.convolve(padded[:, c], kernel, mode="valid") for c in range(track.shape[1])]
    return np.stack(cols, axis=1)


def compute_view(
    positions: Sequence[np.ndarray],
    *,
    follow: bool | None = False,
    root_track: np.ndarray | None = None,
    azim: float | None = None,
    forward: np.ndarray | None = None,
    elev: float = 12.0,
    margin: float = 0.12,
    smooth_frames: int = 9,
    extra_points: Sequence[np.ndarray] = (),
) -> View:
    """A View covering every frame of every pose sequence.

    positions:    list of (F, J_i, 3) world joint positions, all sampled at the same F frames.
    follow:       True: the box follows `root_track` horizontally (smoothed); False: one box
                  over the whole clip; None: follow when the root travels more than the body's
                  height (walking clips), so the person isn't a dot in a big empty box.
    root_track:   (F, 3) point to follow (default: joint 0 of the first sequence).
    azim:         camera azimuth (deg); default from `forward` (3,), else looking from +Z/+X.
    extra_points: (F, M, 3) arrays (markers) that must stay in the box too.
    """
    pos = [np.asarray(p, dtype=np.float64) for p in positions]
    if not pos:
        raise ValueError("compute_view needs at least one pose sequence")
    n_frames = pos[0].shape[0]
    if any(p.ndim != 3 or p.shape[0] != n_frames or p.shape[2] != 3 for p in pos):
        raise ValueError("every pose sequence must be (F, J, 3) with the same F")
    pts = pos + [np.asarray(e, dtype=np.float64) for e in extra_points]
    stacked = np.concatenate([p.reshape(n_frames, -1, 3) for p in pts], axis=1)  # (F, N, 3)
    finite = np.isfinite(stacked).all(axis=-1)
    if not finite.any():
        raise ValueError("no finite joint positions to draw")
    lo = np.array([np.nanmin(np.where(finite, stacked[..., k], np.nan)) for k in range(3)])
    hi = np.array([np.nanmax(np.where(finite, stacked[..., k], np.nan)) for k in range(3)])
    floor = float(lo[1])
    height = max(float(hi[1] - lo[1]), 0.5)
    track = pos[0][:, 0] if root_track is None else np.asarray(root_track, dtype=np.float64)
    travel = float(np.ptp(track[:, [0, 2]], axis=0).max()) if n_frames > 1 else 0.0
    if follow is None:
        follow = travel > height

    if follow:
        track = _smooth(track, smooth_frames)
        rel = stacked - track[:, None, :]
        half_h = np.nanmax(np.abs(np.where(finite[..., None], rel, np.nan)), axis=(0, 1))
        half = np.maximum(half_h, 0.5 * height)  # a square-ish floor patch around the body
        half[[0, 2]] = max(half[0], half[2])
        center = track.copy()
    else:
        # at least a floor patch of 0.7 body heights: a lone pose in a pencil-thin box looks odd
        half = np.maximum((hi - lo) / 2, 0.35 * height)
        center = np.repeat(((lo + hi) / 2)[None], n_frames, axis=0)
    # vertical: floor to top, the same every frame
    half[1] = (hi[1] - floor) / 2
    center[:, 1] = floor + half[1]
    half = half * (1 + margin) + 0.02
    if azim is None:
        azim = heading_azim(forward) if forward is not None else 55.0
    return View(center, half, floor, elev=float(elev), azim=float(azim), follow=bool(follow))


def setup_axes(ax: Axes, view: View, *, show_axes: bool = False, zoom: float = 1.5) -> None:
    """Equal-aspect box, camera and limits of `view` on a 3D axes (axis panes hidden by default)."""
    hx, hy, hz = view.half_extent
    # a long flat box (a fixed camera over a long walk) projects wider than a cube: zoom less
    # so its ends stay inside the panel
    zoom *= float(np.clip(np.sqrt(1.2 * hy / max(hx, hz)), 0.6, 1.0))
    ax.set_box_aspect((hz, hx, hy), zoom=zoom)  # drawn (z, x, y): box ratios = data ratios
    ax.view_init(elev=view.elev, azim=view.azim)
    ax.set_proj_type("persp", focal_length=1.6)
    set_frame_limits(ax, view, 0)
    if show_axes:
        ax.set_xlabel("Z (m)")
        ax.set_ylabel("X (m)")
        ax.set_zlabel("Y (m)")
    else:
        ax.set_axis_off()


def set_frame_limits(ax: Axes, view: View, frame: int) -> None:
    """Axis limits at `frame` (they only change when the view follows the root)."""
    lim = view.limits(frame)
    ax.set_xlim(*lim[2])
    ax.set_ylim(*lim[0])
    ax.set_zlim(*lim[1])


class FloorGrid:
    """Grid lines on the floor at multiples of `step` metres, moving with a following view.

    One line collection per axes: drawing cost does not grow with the number of lines.
    """

    def __init__(self, ax: Axes, view: View, step: float = 0.5, color: str = "#d4d4d4"):
        self.view = view
        span = 2 * max(view.half_extent[0], view.half_extent[2])
        self.step = step if span / step <= 24 else float(np.ceil(span / 24 / step) * step)
        # created with its segments: matplotlib < 3.9 can't add an empty 3D collection
        self.lines = Line3DCollection(self.segments(0), colors=color, linewidths=0.8, zorder=0)
        ax.add_collection3d(self.lines)

    def segments(self, frame: int) -> np.ndarray:
        """(L, 2, 3) drawn-space segments of the grid inside the box at `frame`."""
        lim = self.view.limits(frame)
        segs = []
        for axis, other in ((0, 2), (2, 0)):
            first = np.ceil(lim[axis, 0] / self.step - 1e-9) * self.step
            for v in np.arange(first, lim[axis, 1] + 1e-9, self.step):
                seg = np.zeros((2, 3))
                seg[:, axis] = v
                seg[:, 1] = self.view.floor
                seg[:, other] = lim[other]
                segs.append(seg)
        return to_plot(np.array(segs).reshape(-1, 2, 3))

    def update(self, frame: int) -> None:
        self.lines.set_segments(self.segments(frame))


class PoseArtist:
    """One skeleton on a 3D axes, updated per frame: the bones as one line collection and the
    joints as one scatter (two artists whatever J, so an animation frame draws fast).

    parents: J parent indices (-1 for the root). color: used when no errors are given.
    cmap/norm: colour joints (and the bone leading to each) by a per-joint error.
    """

    def __init__(
        self,
        ax: Axes,
        parents: Sequence[int],
        *,
        color: str = NEUTRAL,
        cmap: Colormap | None = None,
        norm: Normalize | None = None,
        label: str | None = None,
        linewidth: float = 2.6,
        joint_size: float = 5.0,
        alpha: float = 1.0,
    ):
        self.parents = list(parents)
        self.color = color
        self.cmap = cmap
        self.norm = norm
        self.bones = np.array([j for j, p in enumerate(self.parents) if p >= 0], dtype=np.int64)
        self.bone_parents = np.array([self.parents[j] for j in self.bones], dtype=np.int64)
        self.bone_lines = Line3DCollection(
            np.zeros((len(self.bones), 2, 3)),
            colors=color,
            linewidths=linewidth,
            alpha=alpha,
            capstyle="round",
        )
        ax.add_collection3d(self.bone_lines)
        j = len(self.parents)
        self.joint_dots = ax.scatter(
            np.zeros(j),
            np.zeros(j),
            np.zeros(j),
            s=joint_size**2,
            c=[to_rgba(color)] * j,
            edgecolors="#202020",
            linewidths=0.6,
            alpha=alpha,
            depthshade=False,  # exact colours: they encode the error
        )
        # a proxy handle for legends, drawn nowhere
        self.handle = ax.plot([], [], [], color=color, lw=linewidth, marker="o", label=label)[0]

    def joint_colors(self, errors: np.ndarray | None) -> np.ndarray:
        """(J,) errors -> (J, 4) RGBA; NaN errors get a light grey."""
        j = len(self.parents)
        if errors is None or self.cmap is None or self.norm is None:
            return np.tile(to_rgba(self.color), (j, 1))
        errors = np.asarray(errors, dtype=np.float64)
        rgba = np.asarray(self.cmap(self.norm(np.nan_to_num(errors, nan=0.0))))
        rgba[np.isnan(errors)] = to_rgba(NAN_COLOR)
        return rgba

    def update(self, positions: np.ndarray, errors: np.ndarray | None = None) -> None:
        """positions: (J, 3) world; errors: optional (J,) values for the colour map."""
        p = to_plot(np.asarray(positions, dtype=np.float64))
        colors = self.joint_colors(errors)
        self.bone_lines.set_segments(np.stack([p[self.bone_parents], p[self.bones]], axis=1))
        self.bone_lines.set_color(colors[self.bones])
        self.joint_dots.set_facecolor(colors)
        self.joint_dots.set_offsets(p[:, :2])
        self.joint_dots.set_3d_properties(p[:, 2], "z")


class MarkerArtist:
    """Markers (M, 3) as hollow diamonds: a symbol unlike the joint dots, in a colour unlike
    either skeleton, so a marker on top of a joint still reads as a marker."""

    def __init__(self, ax: Axes, *, color: str = MARKER_COLOR, size: float = 9.0, label="markers"):
        self.line = ax.plot(
            [], [], [], ls="none", marker="D", ms=size, mfc="none", mec=color, mew=1.8, label=label
        )[0]

    def update(self, markers: np.ndarray) -> None:
        p = to_plot(markers)
        self.line.set_data_3d(p[:, 0], p[:, 1], p[:, 2])


def error_norm(errors: np.ndarray | None, vmax: float | None = None, floor: float = 1.0):
    """A Normalize from 0 to `vmax` (default: the 99th percentile of `errors`, at least
    `floor`, rounded up to a readable number), fixed over a clip so colours keep their meaning."""
    if vmax is None:
        finite = np.asarray(errors, dtype=np.float64) if errors is not None else np.zeros(1)
        finite = finite[np.isfinite(finite)]
        top = float(np.percentile(finite, 99)) if finite.size else 0.0
        vmax = _nice_ceil(max(top, floor))
    return Normalize(vmin=0.0, vmax=float(vmax), clip=True)


def _nice_ceil(x: float) -> float:
    """The smallest of 1, 2, 2.5, 5 x 10^k that is >= x."""
    k = np.floor(np.log10(x))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * 10**k >= x * (1 - 1e-9):  # 10.000000001 is 10, not 20
            return float(m * 10**k)
    return float(10 ** (k + 1))


def add_colorbar(fig: Figure, cax_rect, cmap: Colormap, norm: Normalize, label: str):
    """A vertical colour bar in its own axes at `cax_rect` (left, bottom, width, height)."""
    from matplotlib.cm import ScalarMappable

    cax = fig.add_axes(cax_rect)
    cb = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), cax=cax)
    cb.set_label(label, fontsize=9)
    cb.ax.tick_params(labelsize=8)
    return cb


def colorbar_image(
    cmap: Colormap, norm: Normalize, label: str, height_px: int, dpi: int = 100
) -> np.ndarray:
    """(h, w, 4) uint8 RGBA picture of a vertical colour bar with ticks and label.

    Animations paste this once (`Figure.figimage`) instead of redrawing a colour bar's ticks
    and texts every frame, which would cost more than the skeletons themselves.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    w_px = 84
    fig = Figure(figsize=(w_px / dpi, height_px / dpi), dpi=dpi, facecolor="white")
    canvas = FigureCanvasAgg(fig)
    margin = min(0.1, 12.0 / height_px)
    add_colorbar(fig, (8.0 / w_px, margin, 14.0 / w_px, 1 - 2 * margin), cmap, norm, label)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba()).copy()


def plot_pose(
    ax: Axes,
    positions: np.ndarray,
    parents: Sequence[int],
    *,
    view: View | None = None,
    errors: np.ndarray | None = None,
    cmap: Colormap | None = None,
    norm: Normalize | None = None,
    markers: np.ndarray | None = None,
    label: str | None = None,
    color: str = NEUTRAL,
    alpha: float = 1.0,
    floor: bool = True,
) -> PoseArtist:
    """Draw one pose (J, 3) on a 3D axes, the one-shot form of `PoseArtist`.

    view: limits and camera (default: fitted to this pose and the markers); errors (J,)
    colour the joints with `cmap`/`norm` (defaults: `error_cmap()`, 0 to the max error);
    markers (M, 3) are drawn as diamonds; label names the pose in a legend.
    """
    positions = np.asarray(positions, dtype=np.float64)
    if view is None:
        extra = [] if markers is None else [np.asarray(markers)[None]]
        view = compute_view([positions[None]], extra_points=extra)
        setup_axes(ax, view)
    if floor:
        FloorGrid(ax, view)
    if errors is not None:
        cmap = cmap or error_cmap()
        norm = norm or error_norm(errors)
    artist = PoseArtist(ax, parents, color=color, cmap=cmap, norm=norm, label=label, alpha=alpha)
    artist.update(positions, errors)
    if markers is not None:
        MarkerArtist(ax).update(np.asarray(markers, dtype=np.float64))
    return artist
