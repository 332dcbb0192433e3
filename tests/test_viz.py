"""motionprior.viz: animations (GIF/MP4/frames), error figures and the motionprior-view CLI.

Rendered from a real CMU walk (02_01, retargeted to the canonical body, 30 fps, 2 s).
"""

from __future__ import annotations

import inspect
from dataclasses import replace

import imageio.v3 as iio
import numpy as np
import pytest
from matplotlib.colors import to_rgb
from scipy.spatial.transform import Rotation

from motionprior.cli.view import main as view_main
from motionprior.data.catalog import Catalog
from motionprior.data.io import save_bvh
from motionprior.recon.markers import load_markerset, synthesize_markers
from motionprior.viz import (
    animate,
    compare_positions,
    compute_view,
    error_over_time,
    error_vs_k_panels,
    error_vs_parameter,
    figure_to_array,
    joint_positions,
    per_joint_error_bars,
    plot_pose,
    reference_vs_reconstruction,
    render,
    render_frames,
    to_video_tensor,
)
from motionprior.viz.skeleton_plot import MARKER_COLOR, error_cmap


@pytest.fixture(scope="module")
def walk(data_dir):
    cat = Catalog.read(data_dir)
    clip = cat.select(skeleton="cmu-asf", category="walking").clips[0]  # CMU 02_01
    m = cat.load(clip, fps=30).slice(0, 60)
    m.name = "02_01"
    return m


def rotate_joint(motion, joint: str, degrees: float, name: str = "recon"):
    """`motion` with `joint` swung forward by `degrees` about its local X axis."""
    rot = motion.local_rotations.copy()
    j = motion.skeleton.index(joint)
    rot[:, j] = Rotation.from_euler("x", degrees, degrees=True).as_matrix() @ rot[:, j]
    return replace(motion, local_rotations=rot, name=name)


def shifted(motion, dx: float, name: str = "recon"):
    """`motion` moved `dx` metres along X: every joint 100 * dx cm off."""
    return replace(motion, root_positions=motion.root_positions + [dx, 0.0, 0.0], name=name)


def count_near(frames: np.ndarray, rgb, tol: float = 40.0) -> int:
    """How many pixels of (..., 3) frames are within `tol` of colour `rgb` (0-1 floats)."""
    target = np.asarray(rgb[:3]) * 255.0
    return int((np.linalg.norm(frames.astype(np.float64) - target, axis=-1) < tol).sum())


def test_render_side_gif(tmp_path, walk):
    rec = rotate_joint(walk, "r_shoulder", 40.0)
    cmp = compare_positions(walk, rec)
    assert cmp.frames == 60 and np.nanmax(cmp.errors) > 10.0  # the hand swings > 10 cm
    out = tmp_path / "side.gif"
    info = render([walk, rec], out, labels=["ref", "recon"], errors=cmp.errors, fps=15)
    assert (info.frames, info.fps, info.seconds) == (30, 15.0, 2.0)
    frames = iio.imread(out, index=None)
    assert frames.shape == (30, info.height, info.width, 3) == (30, 440, 880, 3)
    assert frames.dtype == np.uint8
    # the motion moves: above the clock strip, every frame differs from the one before
    body = frames[:, :-30].astype(np.int16)
    step = np.abs(np.diff(body, axis=0)).mean(axis=(1, 2, 3))
    assert (step > 0).all()
    assert np.abs(body[0] - body[-1]).mean() > step.mean()


def test_render_overlay_gif_with_markers(tmp_path, walk):
    markers, _ = synthesize_markers(walk, load_markerset("sparse6"))
    out = tmp_path / "overlay.gif"
    info = render(
        [walk, shifted(walk, 0.05)],
        out,
        layout="overlay",
        markers=markers,
        max_seconds=1.0,
        size=(360, 300),
    )
    frames = iio.imread(out, index=None)
    assert info.frames == 30 and frames.shape == (30, 300, 360, 3)
    assert count_near(frames[0], to_rgb(MARKER_COLOR)) > 50  # the diamonds are drawn
    without = render_frames(
        [walk, shifted(walk, 0.05)], layout="overlay", max_seconds=1.0, size=(360, 300)
    )
    assert count_near(without[0], to_rgb(MARKER_COLOR)) < 5


def test_color_by_error_follows_the_perturbation(walk):
    """Same walk, once with a 10 cm offset: only the perturbed one lights up hot colours."""
    hot = error_cmap()(1.0)
    counts = {}
    for dx in (0.0, 0.10):
        rec = shifted(walk, dx)
        errors = compare_positions(walk, rec).errors
        assert np.allclose(errors, 100 * dx, atol=1e-6)
        frames = render_frames(
            [walk, rec], errors=errors, error_max=10.0, fps=10, max_seconds=0.5, size=(440, 260)
        )
        counts[dx] = count_near(frames, hot)
    # the colour bar is hot at its top in both; the perturbed skeleton adds many more
    assert counts[0.10] > counts[0.0] + 200


def test_render_frames_shape_and_video_tensor(walk):
    frames = render_frames([walk], fps=10, max_seconds=1.0, size=(200, 160))
    assert frames.shape == (10, 160, 200, 3) and frames.dtype == np.uint8
    video = to_video_tensor(frames)
    assert tuple(video.shape) == (1, 10, 3, 160, 200)  # SummaryWriter.add_video: (N,T,C,H,W)
    assert (video[0, 3].permute(1, 2, 0).numpy() == frames[3]).all()


def test_frame_skipping_and_time_window(data_dir):
    cat = Catalog.read(data_dir)
    m120 = cat.load(cat.select(skeleton="cmu-asf", category="walking").clips[0])
    assert m120.fps == 120
    times, fps = animate.frame_times([m120])  # default min(120, 30)
    assert fps == 30 and len(times) == int(m120.duration * 30)
    assert (animate.frame_indices(m120, times[:4]) == [0, 4, 8, 12]).all()
    times, fps = animate.frame_times([m120], fps=12, start=1.0, max_seconds=0.5)
    assert fps == 12 and len(times) == 6 and times[0] == 1.0
    assert animate.frame_indices(m120, times)[0] == 120
    with pytest.raises(ValueError, match="past the end"):
        animate.frame_times([m120], start=60.0)
    assert animate.gif_durations(30, 30.0) == [30, 40, 30] * 10  # sums to 1 s exactly


def test_view_is_fixed_or_follows_the_root(walk):
    pos = joint_positions(walk)  # (60, 22, 3)
    root = pos[:, 0]
    fixed = compute_view([pos], follow=False)
    lim0 = fixed.limits(0)
    assert all((fixed.limits(f) == lim0).all() for f in range(60))
    assert (pos >= lim0[:, 0] - 1e-9).all() and (pos <= lim0[:, 1] + 1e-9).all()
    assert np.isclose(fixed.floor, pos[..., 1].min())
    follow = compute_view([pos], follow=True)
    assert np.ptp(follow.center[:, 2]) > 1.5  # 02_01 walks about 2.4 m along +Z in 2 s
    assert np.abs(follow.center[5:-5, [0, 2]] - root[5:-5, [0, 2]]).max() < 0.1
    for f in range(60):
        lim = follow.limits(f)
        assert (pos[f] >= lim[:, 0] - 1e-9).all() and (pos[f] <= lim[:, 1] + 1e-9).all()
    assert compute_view([pos], follow=None).follow  # walks further than its height
    assert not compute_view([pos[:3]], follow=None).follow  # 0.1 s: stands still


def test_figures_have_the_right_artists(walk):
    names = walk.skeleton.joint_names
    j = len(names)
    rng = np.random.default_rng(0)
    fig = per_joint_error_bars(names, {"fa": rng.random(j), "ppca": rng.random(j)}, unit="deg")
    ax = fig.axes[0]
    assert len(ax.patches) == 2 * j
    assert [t.get_text() for t in ax.get_xticklabels()] == names
    fig = error_over_time(np.arange(60) / 30, {m: rng.random(60) for m in ("a", "b", "c")})
    assert len(fig.axes[0].get_lines()) == 3
    fig = error_vs_parameter(
        [1, 2, 4, 8],
        {"K": [4.0, 3.0, 2.5, 2.4], "d": [5.0, 3.5, 3.0, 2.9]},
        "K",
        "error (cm)",
        logx=True,
    )
    assert len(fig.axes[0].get_lines()) == 2 and fig.axes[0].get_xscale() == "log"
    with pytest.raises(ValueError, match="must be"):
        per_joint_error_bars(names, {"fa": rng.random(j - 1)})
    ks = np.array([5, 10, 20, 50])
    panels = {"fa": {"d = 2": (ks, rng.random(4)), "d = 5": (ks, rng.random(4))}}
    panels["isotropic"] = {"no d": (ks, rng.random(4))}
    fig = error_vs_k_panels(panels, "error (deg)")
    assert [len(ax.get_lines()) for ax in fig.axes] == [2, 1]
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["5", "10", "20", "50"]
    with pytest.raises(ValueError, match="must be"):
        error_vs_k_panels({"fa": {"d = 2": (ks, rng.random(3))}}, "error")


def test_reference_vs_reconstruction_figure(walk):
    rec = rotate_joint(walk, "r_shoulder", 40.0)
    cmp = compare_positions(walk, rec)
    p, q = joint_positions(walk)[30], joint_positions(rec)[30]
    names = list(walk.skeleton.joint_names)
    markers, _ = synthesize_markers(walk, load_markerset("sparse6"))
    fig = reference_vs_reconstruction(
        p, q, walk.skeleton.parents, cmp.errors[30], markers[30], joint_names=names
    )
    assert len(fig.axes) == 3  # two views and the colour bar
    assert any("worst r_wrist" in t.get_text() for t in fig.texts)
    img = figure_to_array(fig)
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    assert count_near(img, error_cmap()(1.0)) > 20  # the wrist, at the top of the scale
    with pytest.raises(ValueError):
        reference_vs_reconstruction(p, q[:-1], walk.skeleton.parents, cmp.errors[30])


def test_plot_pose_and_tensorboard_figure(tmp_path, walk):
    from matplotlib.figure import Figure
    from torch.utils.tensorboard import SummaryWriter

    fig = Figure(figsize=(3, 3))
    ax = fig.add_subplot(projection="3d")
    errors = np.linspace(0, 10, walk.skeleton.num_joints)
    artist = plot_pose(
        ax, joint_positions(walk)[0], walk.skeleton.parents, errors=errors, label="ref"
    )
    colors = artist.joint_dots.get_facecolor()
    assert len(np.unique(np.round(colors, 3), axis=0)) > 5  # coloured joint by joint
    with SummaryWriter(tmp_path / "tb") as w:
        w.add_figure("pose", fig, 0)
    assert any((tmp_path / "tb").iterdir())


def test_mp4_or_a_clear_error(tmp_path, walk, monkeypatch):
    out = tmp_path / "walk.mp4"
    if animate.mp4_available():
        info = render([walk], out, fps=10, max_seconds=1.0, size=(200, 160))
        assert info.frames == 10 and iio.imread(out, index=None).shape == (10, 160, 200, 3)
    monkeypatch.setattr(animate, "mp4_available", lambda: False)
    with pytest.raises(RuntimeError, match="imageio-ffmpeg"):
        render([walk], tmp_path / "other.mp4")


def test_render_rejects_bad_inputs(tmp_path, walk):
    with pytest.raises(ValueError, match="gif or .mp4"):
        render([walk], tmp_path / "x.png")
    with pytest.raises(ValueError, match="errors must be"):
        render_frames([walk, walk], errors=np.zeros((59, 22)))
    with pytest.raises(ValueError, match="markers must be"):
        render_frames([walk], markers=np.zeros((60, 3)))
    with pytest.raises(ValueError, match="labels"):
        render_frames([walk, walk], labels=["one"])
    with pytest.raises(ValueError, match="layout"):
        render_frames([walk], layout="grid")


# ---- motionprior-view ---------------------------------------------------------------------


@pytest.fixture()
def bvh_pair(tmp_path, walk):
    ref, rec = tmp_path / "ref.bvh", tmp_path / "rec.bvh"
    save_bvh(walk, ref)
    save_bvh(shifted(walk, 0.10).slice(0, 45), rec)  # 10 cm off, and 15 frames shorter
    return ref, rec


def test_cli_color_by_error_writes_a_gif(tmp_path, bvh_pair, capsys):
    ref, rec = bvh_pair
    out = tmp_path / "view.gif"
    rc = view_main(
        [
            str(ref),
            str(rec),
            "--out",
            str(out),
            "--color-by-error",
            "--labels",
            "ref,recon",
            "--fps",
            "15",
            "--error-max",
            "10",  # the top of the scale (default 25 cm)
        ]
    )
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "comparing the first 45 frames" in text
    assert "mean 10.00 cm" in text
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == 22 and frames.shape[-1] == 3  # 45 frames at 30 fps -> 1.5 s
    assert count_near(frames, error_cmap()(1.0)) > 1000  # every joint 10 cm off: all hot


def test_cli_overlay_with_markers(tmp_path, bvh_pair, walk, capsys):
    ref, rec = bvh_pair
    markers, _ = synthesize_markers(walk, load_markerset("sparse6"))
    npz = tmp_path / "markers.npz"
    np.savez(npz, positions=markers, names=np.array(load_markerset("sparse6").names))
    out = tmp_path / "overlay.gif"
    rc = view_main(
        [
            str(ref),
            str(rec),
            "--out",
            str(out),
            "--overlay",
            "--markers",
            str(npz),
            "--start",
            "0.5",
            "--seconds",
            "1",
            "--fps",
            "10",
            "--size",
            "320x240",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    frames = iio.imread(out, index=None)
    assert frames.shape == (10, 240, 320, 3)
    assert count_near(frames, to_rgb(MARKER_COLOR)) > 100


@pytest.mark.parametrize(
    "case, message",
    [
        ("missing", "cannot read file"),
        ("garbage", "garbage.bvh"),
        ("binary", "binary data"),
        ("bad_out", "must end in .gif or .mp4"),
        ("labels", "--labels has 1 names for 2 motions"),
        ("one_motion", "needs exactly two motions"),
        ("markers", "not an NPZ file"),
        ("markers_shape", "positions must be (T, M, 3)"),
        ("start", "past the end"),
        ("size", "--size must look like"),
    ],
)
def test_cli_bad_input_is_one_line_without_traceback(
    tmp_path, bvh_pair, walk, capsys, case, message
):
    ref, rec = (str(p) for p in bvh_pair)
    out = str(tmp_path / "x.gif")
    garbage = tmp_path / "garbage.bvh"
    garbage.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 zero\n")
    binary = tmp_path / "binary.bvh"
    binary.write_bytes(b"\x00\x01\x02" * 100)
    bad_npz = tmp_path / "m.npz"
    bad_npz.write_text("positions")
    flat_npz = tmp_path / "flat.npz"
    np.savez(flat_npz, positions=np.zeros((60, 3)))
    argv = {
        "missing": [str(tmp_path / "nowhere.bvh"), "--out", out],
        "garbage": [str(garbage), "--out", out],
        "binary": [str(binary), "--out", out],
        "bad_out": [ref, "--out", str(tmp_path / "x.png")],
        "labels": [ref, rec, "--out", out, "--labels", "ref"],
        "one_motion": [ref, "--out", out, "--color-by-error"],
        "markers": [ref, "--out", out, "--markers", str(bad_npz)],
        "markers_shape": [ref, "--out", out, "--markers", str(flat_npz)],
        "start": [ref, "--out", out, "--start", "99"],
        "size": [ref, "--out", out, "--size", "big"],
    }[case]
    rc = view_main(argv)
    err = capsys.readouterr().err
    assert rc == 1
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("motionprior-view: error: ")
    assert message in lines[0]
    assert not (tmp_path / "x.gif").exists()


def test_cli_usage_errors_exit_2(capsys):
    assert view_main([]) == 2  # argparse: no motion, no --out
    assert "usage: motionprior-view" in capsys.readouterr().err


def test_cli_retargets_two_rigs_to_the_canonical_body(tmp_path, data_dir, capsys):
    """A native CMU BVH against a canonical-body reconstruction.bvh: both are put on the
    canonical body for the user (no 'share no joint names' error), and the same motion is
    0 cm off; the colour scale is the one reconstruction.gif uses."""
    from motionprior.inputs import load_motion_file
    from motionprior.viz.animate import ERROR_MAX_CM
    from tests.samples import SMALL_BVH

    native = data_dir / SMALL_BVH
    rec = tmp_path / "reconstruction.bvh"
    save_bvh(load_motion_file(native).canonical.slice(0, 30), rec)
    out = tmp_path / "view.gif"
    argv = [str(native), str(rec), "--out", str(out), "--color-by-error", "--seconds", "0.1"]
    rc = view_main(argv)
    text = capsys.readouterr()
    assert rc == 0, text.err
    assert "both retargeted to the canonical body" in text.out
    assert "mean 0.00 cm over 22 joints" in text.out, text.out
    assert out.stat().st_size > 0
    assert inspect.signature(render).parameters["error_max"].default == ERROR_MAX_CM == 25.0
