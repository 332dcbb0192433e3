"""`motionprior-view`: animate motion files side by side or overlaid, as a GIF or MP4.

    motionprior-view REF.bvh [OTHER.bvh ...] --out out.gif [--overlay] [--labels ref,recon]
                     [--markers markers.npz] [--color-by-error] [--start S --seconds N]
                     [--fps F] [--size WxH] [--follow | --no-follow] [--error-max CM]

--color-by-error (two motions) colours the second motion's joints by their distance to the
first's joints of the same name, in cm, frame by frame, on a scale of 0 to --error-max (25 cm,
as reconstruction.gif). Two motions on different rigs (a native BVH or AMC and motionprior's
canonical-body reconstruction.bvh, even where a few joint names happen to agree) are both
retargeted to the canonical body first, as the catalog loads clips (a T-pose first frame
dropped), and compared on its 22 joints. Markers are drawn (as diamonds) only with
--markers: a marker recording (.csv or .npz, motionprior.data.io.recording) or an NPZ with
`positions` (T, M, 3) in metres, T the first motion's frames, and optionally `names` (M,).
Bad input ends with a one-line error and exit status 1 (2 for bad arguments).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from motionprior.data import canonical
from motionprior.data.io import MotionFormatError, load_motion
from motionprior.data.motion import Motion
from motionprior.viz.animate import ERROR_MAX_CM

PROG = "motionprior-view"


class InputError(Exception):
    """Bad input: reported as one line, without a traceback."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Animate motions (BVH / AMC) side by side or overlaid, as a GIF or MP4.",
    )
    p.add_argument("motions", nargs="+", metavar="MOTION", help="motion files (.bvh or .amc)")
    p.add_argument("--out", help="output file: .gif, or .mp4 (imageio-ffmpeg)")
    p.add_argument(
        "--rerun",
        nargs="?",
        const="",
        metavar="FILE.rrd",
        help="an interactive 3D view (rerun-sdk, the `view` extra) instead of --out: written to "
        "FILE.rrd (open it with `rerun FILE.rrd`), or without FILE shown in a viewer",
    )
    p.add_argument("--overlay", action="store_true", help="draw all motions in one panel")
    p.add_argument("--labels", help="comma-separated labels, one per motion")
    p.add_argument(
        "--markers",
        help="draw markers (diamonds): a recording .csv/.npz, or an NPZ of positions (T, M, 3) m",
    )
    p.add_argument("--asf", help="the skeleton (.asf) of .amc motions (default: the one beside)")
    p.add_argument(
        "--color-by-error",
        action="store_true",
        help="colour the second motion's joints by position error against the first (cm)",
    )
    p.add_argument("--start", type=float, default=0.0, help="start time, seconds (default 0)")
    p.add_argument("--seconds", type=float, help="at most this many seconds from --start")
    p.add_argument("--fps", type=float, help="output frame rate (default min(fps, 30))")
    p.add_argument("--size", help="frame size in pixels, WxH (default from the layout)")
    follow = p.add_mutually_exclusive_group()
    follow.add_argument(
        "--follow",
        dest="follow",
        action="store_true",
        default=None,
        help="keep the camera on the first motion's root (default: when it "
        "walks further than its height)",
    )
    follow.add_argument(
        "--no-follow",
        dest="follow",
        action="store_false",
        help="one fixed camera over the whole clip",
    )
    p.add_argument(
        "--error-max",
        type=float,
        default=ERROR_MAX_CM,
        help=f"top of the colour scale, cm (default {ERROR_MAX_CM:g}, as reconstruction.gif)",
    )
    p.add_argument("--title", help="a title above the panels")
    return p


def parse_size(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size must look like 800x440, got {text!r}") from None
    if not (32 <= w <= 4096 and 32 <= h <= 4096):
        raise InputError(f"--size {w}x{h} out of range (32 to 4096 pixels a side)")
    return w, h


def load_markers(path: str) -> np.ndarray:
    """(T, M, 3) marker positions from a recording (.csv, or an .npz in the
    motionprior.data.io.recording format) or a plain NPZ of `positions`, or InputError saying
    what is wrong."""
    from motionprior.data.io.recording import read_recording

    if Path(path).suffix.lower() == ".csv":
        try:
            return read_recording(path).positions
        except (ValueError, FileNotFoundError) as e:
            raise InputError(str(e)) from None
    try:
        with open(path, "rb") as f:
            magic = f.read(4)
    except FileNotFoundError:
        raise InputError(f"{path}: no such marker file") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read marker file ({e.strerror})") from None
    if magic[:2] != b"PK":
        raise InputError(f"{path}: not an NPZ file (expected numpy.savez output)")
    try:
        with np.load(path, allow_pickle=False) as data:
            if "positions" not in data.files:
                raise InputError(f"{path}: no 'positions' array (found {sorted(data.files)})")
            pos = np.asarray(data["positions"], dtype=np.float64)
            names = data["names"] if "names" in data.files else None
    except InputError:
        raise
    except (OSError, ValueError, EOFError) as e:
        raise InputError(f"{path}: not a readable NPZ marker file ({e})") from None
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[0] == 0:
        raise InputError(f"{path}: positions must be (T, M, 3), got {pos.shape}")
    if names is not None and len(np.atleast_1d(names)) != pos.shape[1]:
        raise InputError(f"{path}: {len(np.atleast_1d(names))} names for {pos.shape[1]} markers")
    return pos


def _time_slice(motion: Motion, start: float, seconds: float | None) -> tuple[int, int]:
    """Frame range [a, b) of `motion` for [start, start + seconds)."""
    a = int(round(start * motion.fps))
    if a >= motion.num_frames:
        raise InputError(
            f"--start {start:g} s is past the end of {motion.name} ({motion.duration:.2f} s)"
        )
    b = (
        motion.num_frames
        if seconds is None
        else min(motion.num_frames, a + max(1, int(round(seconds * motion.fps))))
    )
    return a, b


def _fit_markers(markers: np.ndarray, frames: int) -> tuple[np.ndarray, str | None]:
    """Cut or NaN-pad markers to `frames`, with a note when they did not match."""
    t = markers.shape[0]
    if t == frames:
        return markers, None
    if t > frames:
        return markers[
            :frames
        ], f"markers have {t} frames, the motion {frames}: using the first {frames}"
    pad = np.full((frames - t, *markers.shape[1:]), np.nan)
    return (
        np.concatenate([markers, pad]),
        f"markers have {t} frames, the motion {frames}: no markers after frame {t}",
    )


def _same_rig(a: Motion, b: Motion) -> bool:
    """Whether the two motions have the same joints (then compared joint by joint as they
    are); otherwise both go to the canonical body, so that every joint is compared."""
    return list(a.skeleton.joint_names) == list(b.skeleton.joint_names)


def _canonical(motion: Motion, path: str, asf: str | None, shared: str = "") -> Motion:
    """`motion` on the canonical body (as the catalog loads it: rig detected from the joint
    names, a T-pose first frame dropped); unchanged if it already is on it. `shared`: how
    the two motions' joint names compare, for the error message."""
    if list(motion.skeleton.joint_names) == list(canonical.JOINTS):
        return motion
    from motionprior.errors import InputError as LoadError
    from motionprior.inputs import load_motion_file

    try:
        return load_motion_file(path, "motion", asf=asf).canonical
    except LoadError as e:
        raise InputError(
            f"the two motions are on different skeletons{shared} and {path} cannot be "
            f"retargeted to the canonical body ({e})"
        ) from None


def run(args: argparse.Namespace) -> int:
    if args.rerun is None and not args.out:
        raise InputError("give --out FILE.gif|.mp4, or --rerun [FILE.rrd]")
    if args.rerun is not None:  # the 3D view: per-joint error whenever there are two motions
        args.out = args.out or "view.gif"  # (not written)
        args.color_by_error = args.color_by_error or len(args.motions) == 2
    out = Path(args.out)
    if out.suffix.lower() not in (".gif", ".mp4"):
        raise InputError(f"--out must end in .gif or .mp4, got {out.name!r}")
    if not out.parent.is_dir():
        raise InputError(f"output folder {out.parent} does not exist")
    if args.fps is not None and not args.fps > 0:
        raise InputError(f"--fps must be positive, got {args.fps:g}")
    if args.seconds is not None and not args.seconds > 0:
        raise InputError(f"--seconds must be positive, got {args.seconds:g}")
    if args.start < 0:
        raise InputError(f"--start must be >= 0, got {args.start:g}")
    size = parse_size(args.size)
    labels = None
    if args.labels is not None:
        labels = [s.strip() for s in args.labels.split(",")]
        if len(labels) != len(args.motions):
            raise InputError(f"--labels has {len(labels)} names for {len(args.motions)} motions")
    if args.color_by_error and len(args.motions) != 2:
        raise InputError(f"--color-by-error needs exactly two motions, got {len(args.motions)}")

    motions = []
    for path in args.motions:
        m = load_motion(path, asf=args.asf)
        m.name = Path(path).stem
        motions.append(m)
    if args.color_by_error and not _same_rig(*motions):
        common = set(motions[0].skeleton.joint_names) & set(motions[1].skeleton.joint_names)
        shared = f" (they share {len(common)} joint names)" if common else " (share no joint names)"
        motions = [
            _canonical(m, path, args.asf, shared)
            for m, path in zip(motions, args.motions, strict=True)
        ]
        print(
            "note: the two motions are on different skeletons: both retargeted to the "
            f"canonical body, compared on its {len(canonical.JOINTS)} joints"
        )
    markers = load_markers(args.markers) if args.markers else None

    # the part asked for, frame ranges per motion (they may have different rates)
    ranges = [_time_slice(m, args.start, args.seconds) for m in motions]
    if markers is not None:
        a, b = ranges[0]
        markers, note = _fit_markers(markers[a:b] if a < len(markers) else markers[:0], b - a)
        if note:
            print(f"note: {note}")
    motions = [m.slice(a, b) for m, (a, b) in zip(motions, ranges, strict=True)]

    errors = None
    if args.color_by_error:
        from motionprior.viz.compare import compare_positions

        ref, other = motions
        if abs(other.fps - ref.fps) > 1e-6 * ref.fps:
            print(f"note: {other.name} resampled from {other.fps:g} to {ref.fps:g} fps")
            other = other.resample(ref.fps)
        cmp = compare_positions(ref, other, unit="cm")
        for note in cmp.notes:
            print(f"note: {note}")
        t = cmp.frames
        motions = [ref.slice(0, t), other.slice(0, t)]
        if markers is not None:
            markers = markers[:t]
        errors = cmp.errors
        per_joint = cmp.mean_per_joint()
        worst = int(np.nanargmax(per_joint))
        print(
            f"position error: mean {cmp.mean():.2f} cm over {len(cmp.matched)} joints and {t} "
            f"frames; worst joint {other.skeleton.joint_names[worst]} "
            f"{per_joint[worst]:.2f} cm"
        )

    if args.rerun is not None:
        from motionprior.viz.rerun_view import log_motions, open_stream

        rec = open_stream(args.rerun)
        log_motions(rec, motions, labels, errors, markers, args.error_max)
        rec.flush()
        print(f"wrote {args.rerun}" if args.rerun else "sent to the rerun viewer")
        return 0

    from motionprior.viz.animate import render

    info = render(
        motions,
        out,
        layout="overlay" if args.overlay else "side",
        labels=labels,
        errors=errors,
        markers=markers,
        fps=args.fps,
        size=size,
        follow=args.follow,
        error_max=args.error_max,
        title=args.title,
    )
    print(
        f"wrote {info.path} ({info.frames} frames at {info.fps:g} fps, "
        f"{info.width}x{info.height}, {info.seconds:.2f} s)"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse has printed usage and the error (or --help)
        return int(e.code or 0)
    try:
        return run(args)
    except (InputError, MotionFormatError) as e:
        return _fail(e)
    except (ValueError, KeyError, OSError, RuntimeError, ImportError) as e:
        # bad-but-parsable input found deeper down (shapes, no shared joints, missing ffmpeg)
        return _fail(e.args[0] if isinstance(e, KeyError) and e.args else e)


def _fail(error: object) -> int:
    """Print one line, `motionprior-view: error: ...`, and give the exit status 1."""
    text = " ".join(str(error).splitlines())  # one line even if a message spans several
    print(f"{PROG}: error: {text}", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
