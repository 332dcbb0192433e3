"""Static figures for reports, docs and TensorBoard (`SummaryWriter.add_figure`).

Each function returns a matplotlib Figure on an Agg canvas (no pyplot, so nothing to close
and no GUI backend needed): `fig.savefig(path)` or `figure_to_array(fig)`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from motionprior.viz.skeleton_plot import (
    MARKER_COLOR,
    NEUTRAL,
    PALETTE,
    FloorGrid,
    MarkerArtist,
    PoseArtist,
    add_colorbar,
    compute_view,
    error_cmap,
    error_norm,
    heading_azim,
    setup_axes,
    to_plot,
)

_SECTORS = (
    "front",
    "front-left",
    "left",
    "back-left",
    "back",
    "back-right",
    "right",
    "front-right",
)


def view_name(side: float) -> str:
    """'front', 'front-left', 'left', ...: the nearest 45 deg sector of a camera swing."""
    return _SECTORS[int(round(side / 45.0)) % 8]


def pose_forward(positions: np.ndarray, joint_names: Sequence[str] | None) -> np.ndarray:
    """(3,) horizontal facing of a (J, 3) pose: left hip minus right hip, crossed with up
    (+X left, Y up, +Z forward); +Z when the hips can't be found by name."""
    names = list(joint_names or [])
    if "l_hip" in names and "r_hip" in names:
        left = positions[names.index("l_hip")] - positions[names.index("r_hip")]
        fwd = np.cross(left, [0.0, 1.0, 0.0])
        fwd[1] = 0.0
        if np.linalg.norm(fwd) > 1e-6:
            return fwd / np.linalg.norm(fwd)
    return np.array([0.0, 0.0, 1.0])


def _finish(fig: Figure, ax, title: str | None) -> Figure:
    """The legend, the optional title and a tight layout that every line/bar figure shares."""
    ax.legend(fontsize=8, frameon=False)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig


def _dotted_line(ax, x: np.ndarray, y: np.ndarray, k: int, label: str) -> None:
    """Series k of a swept-parameter plot: a line with a dot at every swept value."""
    ax.plot(x, y, marker="o", ms=4, lw=1.4, color=PALETTE[k % len(PALETTE)], label=label)


def _figure(w: float, h: float, dpi: int = 100) -> Figure:
    fig = Figure(figsize=(w, h), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    return fig


def figure_to_array(fig: Figure) -> np.ndarray:
    """(H, W, 3) uint8 RGB pixels of a figure (for image logs or tests)."""
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _as_series(name: str, values, length: int | None, what: str) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 1 or (length is not None and v.shape[0] != length):
        want = f"({length},)" if length is not None else "1-D"
        raise ValueError(f"{what} {name!r} must be {want}, got shape {v.shape}")
    return v


def per_joint_error_bars(
    names: Sequence[str],
    errors_by_method: Mapping[str, np.ndarray],
    unit: str = "deg",
    *,
    title: str | None = None,
    ylabel: str | None = None,
) -> Figure:
    """Grouped bars: for each of J joints one bar per method (J * methods bars in all).

    names: J joint names. errors_by_method: method -> (J,) errors (NaN: no bar). The legend
    gives each method's mean over joints.
    """
    names = list(names)
    if not errors_by_method:
        raise ValueError("errors_by_method is empty")
    series = {k: _as_series(k, v, len(names), "errors of") for k, v in errors_by_method.items()}
    n_methods = len(series)
    fig = _figure(max(6.0, 0.1 + 0.22 * len(names) * max(1.5, n_methods * 0.8)), 3.8)
    ax = fig.add_subplot()
    width = 0.8 / n_methods
    x = np.arange(len(names))
    for k, (method, err) in enumerate(series.items()):
        mean = np.nanmean(err) if np.isfinite(err).any() else float("nan")
        ax.bar(
            x + (k - (n_methods - 1) / 2) * width,
            np.nan_to_num(err, nan=0.0),
            width,
            color=PALETTE[k % len(PALETTE)],
            label=f"{method} (mean {mean:.2f} {unit})",
        )
    ax.set_xticks(x, names, rotation=60, ha="right", fontsize=8)
    ax.set_xlim(-0.6, len(names) - 0.4)
    ax.set_ylabel(ylabel or f"error ({unit})")
    ax.grid(axis="y", color="#e4e4e4")
    ax.set_axisbelow(True)
    return _finish(fig, ax, title)


def error_over_time(
    times: np.ndarray,
    errors_by_method: Mapping[str, np.ndarray],
    *,
    unit: str = "cm",
    ylabel: str | None = None,
    title: str | None = None,
) -> Figure:
    """One line per method: error (T,) against time (T,) seconds."""
    times = _as_series("times", times, None, "array")
    if not errors_by_method:
        raise ValueError("errors_by_method is empty")
    fig = _figure(7.0, 3.2)
    ax = fig.add_subplot()
    for k, (method, err) in enumerate(errors_by_method.items()):
        ax.plot(
            times,
            _as_series(method, err, len(times), "errors of"),
            lw=1.4,
            color=PALETTE[k % len(PALETTE)],
            label=method,
        )
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel or f"error ({unit})")
    ax.set_xlim(times[0], times[-1] if len(times) > 1 else times[0] + 1)
    ax.set_ylim(bottom=0)
    ax.grid(color="#e4e4e4")
    return _finish(fig, ax, title)


def error_vs_parameter(
    x: np.ndarray,
    series: Mapping[str, np.ndarray],
    xlabel: str,
    ylabel: str,
    *,
    logx: bool = False,
    title: str | None = None,
) -> Figure:
    """One line with dots per series: y (n,) against a swept parameter x (n,) (K, d, noise)."""
    x = _as_series("x", x, None, "array")
    if not series:
        raise ValueError("series is empty")
    fig = _figure(5.5, 3.6)
    ax = fig.add_subplot()
    for k, (name, y) in enumerate(series.items()):
        _dotted_line(ax, x, _as_series(name, y, len(x), "series"), k, name)
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(color="#e4e4e4")
    return _finish(fig, ax, title)


def error_vs_k_panels(
    panels: Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray]]],
    ylabel: str,
    *,
    title: str | None = None,
) -> Figure:
    """One panel per prior (shared y axis), one line per setting: {panel: {line: (K (n,),
    error (n,))}}, K on a log axis labelled at the swept values."""
    if not panels:
        raise ValueError("panels is empty")
    n = len(panels)
    fig = _figure(2.6 * n + 0.6, 3.2)
    axes = fig.subplots(1, n, sharey=True, squeeze=False)[0]
    for ax, (name, lines) in zip(axes, panels.items(), strict=True):
        ks_all: set[float] = set()
        for k, (label, (ks, err)) in enumerate(lines.items()):
            ks = _as_series("K", ks, None, "array")
            _dotted_line(ax, ks, _as_series(label, err, len(ks), "errors of"), k, label)
            ks_all.update(ks.tolist())
        ax.set_xscale("log")
        ticks = sorted(ks_all)
        ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
        ax.minorticks_off()
        ax.set_xlabel("K (components)")
        ax.set_title(name, fontsize=9)
        ax.grid(color="#e4e4e4")
        ax.legend(fontsize=7, frameon=False)
    axes[0].set_ylabel(ylabel)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def _name_joint(ax, positions: np.ndarray, j: int, name: str) -> None:
    """Write `name` beside joint j of a drawn (J, 3) pose, on the side away from the body."""
    from mpl_toolkits.mplot3d import proj3d

    pts = to_plot(positions)
    sx, _, _ = proj3d.proj_transform(pts[:, 0], pts[:, 1], pts[:, 2], ax.get_proj())
    left = sx[j] < np.median(sx)
    x, y, z = pts[j]
    ax.text(
        x,
        y,
        z,
        f"{name}  " if left else f"  {name}",
        ha="right" if left else "left",
        va="center",
        fontsize=9,
        color="#202020",
        bbox=dict(facecolor="white", edgecolor="none", alpha=0.75, pad=0.5),
    )


def reference_vs_reconstruction(
    ref_positions: np.ndarray,
    rec_positions: np.ndarray,
    parents: Sequence[int],
    errors: np.ndarray,
    markers: np.ndarray | None = None,
    *,
    joint_names: Sequence[str] | None = None,
    unit: str = "cm",
    labels: tuple[str, str] = ("reference", "reconstruction"),
    error_max: float | None = None,
    title: str | None = None,
    views: Sequence[float] = (40.0, 100.0),
    forward: np.ndarray | None = None,
    size: tuple[float, float] | None = None,
    dpi: int = 100,
) -> Figure:
    """One pose, the reference as a grey ghost under the reconstruction coloured by error.

    ref_positions, rec_positions: (J, 3) world metres on skeletons sharing `parents`.
    errors: (J,) per-joint error of the reconstruction (in `unit`), on a colour bar.
    markers: optional (M, 3) marker positions (hollow diamonds).
    joint_names: J names; with them the worst joint is named on the figure.
    views: camera swings (deg) from the front towards the character's left, one panel each.
    forward: (3,) world facing of the body (default: from the hips when `joint_names` has
    l_hip and r_hip, else +Z, the canonical forward).
    """
    ref = np.asarray(ref_positions, dtype=np.float64)
    rec = np.asarray(rec_positions, dtype=np.float64)
    errors = np.asarray(errors, dtype=np.float64)
    if ref.shape != rec.shape or ref.ndim != 2 or ref.shape[1] != 3:
        raise ValueError(f"positions must both be (J, 3), got {ref.shape} and {rec.shape}")
    if errors.shape != (ref.shape[0],) or len(parents) != ref.shape[0]:
        raise ValueError(f"errors and parents must have J = {ref.shape[0]} entries")
    if forward is None:
        forward = pose_forward(ref, joint_names)
    extra = [] if markers is None else [np.asarray(markers, dtype=np.float64)[None]]
    n = len(views)
    w, h = size or (3.4 * n + 1.0, 4.8)
    fig = _figure(w, h, dpi)
    cmap, norm = error_cmap(), error_norm(errors, error_max)
    cbar_w = 1.0 / w  # about an inch for the colour bar and its labels
    pw = (1.0 - cbar_w) / n
    top = 1.0 - 0.95 / h  # title, summary and legend rows above the panels
    handles = []
    finite = np.isfinite(errors).any()
    worst = int(np.nanargmax(errors)) if joint_names is not None and finite else None
    for k, side in enumerate(views):
        azim = heading_azim(forward, side)
        view = compute_view(
            [ref[None], rec[None]], extra_points=extra, follow=False, azim=azim, elev=10.0
        )
        ax = fig.add_axes((k * pw, 0.0, pw, top), projection="3d")
        setup_axes(ax, view, zoom=1.25)
        FloorGrid(ax, view, step=0.25)
        ghost = PoseArtist(ax, parents, color=NEUTRAL, alpha=0.4, linewidth=3.6, label=labels[0])
        ghost.update(ref)
        recon = PoseArtist(ax, parents, cmap=cmap, norm=norm, label=labels[1], joint_size=6.5)
        recon.update(rec, errors)
        if markers is not None:
            mk = MarkerArtist(ax, color=MARKER_COLOR)
            mk.update(np.asarray(markers, dtype=np.float64))
        ax.text2D(
            0.5,
            0.02,
            f"{view_name(side)} view",
            transform=ax.transAxes,
            ha="center",
            fontsize=8,
            color="#707070",
        )
        if k == 0:
            # the reconstruction has no single colour: show it mid-scale in the legend
            recon.handle.set_color(cmap(0.5))
            handles = [ghost.handle, recon.handle] + ([mk.line] if markers is not None else [])
            if worst is not None:
                _name_joint(ax, rec, worst, joint_names[worst])
    fig.legend(
        handles=handles,
        loc="upper center",
        ncol=len(handles),
        fontsize=9,
        frameon=False,
        bbox_to_anchor=(0.5, 1.0 - 0.55 / h),
    )
    add_colorbar(
        fig, (1.0 - cbar_w + 0.1 / w, 0.16, 0.2 / w, 0.62), cmap, norm, f"position error ({unit})"
    )
    mean = np.nanmean(errors) if finite else float("nan")
    text = f"mean {mean:.1f} {unit}"
    if worst is not None:
        text += f", worst {joint_names[worst]} {errors[worst]:.1f} {unit}"
    text += "; floor grid 25 cm"
    fig.text(0.5, 1.0 - 0.5 / h, text, ha="center", va="bottom", fontsize=10, color="#303030")
    if title:
        fig.suptitle(title, fontsize=12, y=1.0 - 0.06 / h, va="top")
    return fig
