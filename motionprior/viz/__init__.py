"""Visualisation: skeleton animations (GIF/MP4, TensorBoard video) and error figures.

Everything draws on matplotlib Figures with the Agg canvas, never pyplot, so it runs headless
and leaves no global figure state behind (safe inside training loops).
"""

from __future__ import annotations

from motionprior.viz.animate import RenderInfo, render, render_frames, to_video_tensor
from motionprior.viz.compare import Comparison, compare_positions, joint_positions
from motionprior.viz.figures import (
    error_over_time,
    error_vs_k_panels,
    error_vs_parameter,
    figure_to_array,
    per_joint_error_bars,
    reference_vs_reconstruction,
)
from motionprior.viz.skeleton_plot import View, compute_view, plot_pose

__all__ = [
    "render",
    "render_frames",
    "to_video_tensor",
    "RenderInfo",
    "compare_positions",
    "joint_positions",
    "Comparison",
    "per_joint_error_bars",
    "error_over_time",
    "reference_vs_reconstruction",
    "error_vs_parameter",
    "error_vs_k_panels",
    "figure_to_array",
    "plot_pose",
    "compute_view",
    "View",
]
