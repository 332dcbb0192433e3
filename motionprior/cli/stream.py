"""`motionprior-stream`: live reconstruction of marker / tracker samples arriving over UDP.

    motionprior-stream --prior prior.pt --markerset sparse6 --skeleton subject.bvh \
        --listen 127.0.0.1:9000 --send 127.0.0.1:39539 --record live.bvh [--rerun [live.rrd]]

Transport: OSC over UDP (`python-osc`). OSC rather than LSL: it is what the receiving end
speaks -- the VMC protocol (VSeeFace, VirtualMotionCapture, Unity/Unreal VMC receivers, Blender
VMC add-ons), TouchDesigner, Max -- so one library carries the samples in and the pose out,
and it is pure Python (pylsl 1.18.6 also installs here, bundling liblsl; LSL is the lab-sync
choice, not what a game engine listens to).

In, one OSC message per capture frame, to ``--listen``::

    /motionprior/frame  i frame  d send_time  d x0 d y0 d z0 [d qw0 d qx0 d qy0 d qz0] ...

frame counts up by one (a gap is counted as dropped frames); send_time is the sender's
``time.monotonic()`` (the same clock on one machine: end-to-end latency is measured from it);
then per marker of the markerset, in its order, the position (metres, canonical world, Y up)
and, with ``--orientations``, the orientation as a unit quaternion (scalar first); NaN where a
sample is missing (OSC doubles, so the solver sees the sender's values bit for bit).
``/motionprior/end`` stops the server.

Out, one OSC bundle per solved frame, to ``--send``, VMC-style: ``/VMC/Ext/Root/Pos "Hips" px
py pz qx qy qz qw``, ``/VMC/Ext/Bone/Pos <Unity HumanBodyBones name> 0 0 0 qx qy qz qw`` per
joint (local rotation relative to the T-pose, which is Unity's humanoid rest pose too),
``/VMC/Ext/T <time>``, ``/VMC/Ext/OK 1``, and ``/motionprior/pose i frame d send_time`` (so a
receiver can measure the whole loop). VMC is Unity's left-handed frame: X is mirrored (the
canonical world is right-handed, +X the body's left).

Each frame is solved by `StreamingReconstructor.step` (``--recon gn``, one torch thread by
default) as it arrives; frames are never skipped, so a slow frame delays the next ones (the
latency shows it). Live figures (latency median / p95, dropped frames) are printed every
``--report`` seconds and at the end; ``--record out.bvh`` writes the solved frames as BVH.
"""

from __future__ import annotations

import argparse
import math
import socket
import struct
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

PROG = "motionprior-stream"
FRAME_ADDRESS = "/motionprior/frame"
END_ADDRESS = "/motionprior/end"
POSE_ADDRESS = "/motionprior/pose"

#: canonical joint -> Unity HumanBodyBones name (what VMC receivers map)
UNITY_BONES = {
    "pelvis": "Hips",
    "l_hip": "LeftUpperLeg",
    "l_knee": "LeftLowerLeg",
    "l_ankle": "LeftFoot",
    "l_toe": "LeftToes",
    "r_hip": "RightUpperLeg",
    "r_knee": "RightLowerLeg",
    "r_ankle": "RightFoot",
    "r_toe": "RightToes",
    "spine": "Spine",
    "spine1": "Chest",
    "spine2": "UpperChest",
    "neck": "Neck",
    "head": "Head",
    "l_collar": "LeftShoulder",
    "l_shoulder": "LeftUpperArm",
    "l_elbow": "LeftLowerArm",
    "l_wrist": "LeftHand",
    "r_collar": "RightShoulder",
    "r_shoulder": "RightUpperArm",
    "r_elbow": "RightLowerArm",
    "r_wrist": "RightHand",
}


def _address(text: str, what: str) -> tuple[str, int]:
    host, _, port = str(text).rpartition(":")
    try:
        return host or "127.0.0.1", int(port)
    except ValueError:
        raise ValueError(f"{what} must be host:port, got {text!r}") from None


def frame_message(
    frame: int, send_time: float, positions: np.ndarray, rotations: np.ndarray | None = None
) -> bytes:
    """The OSC datagram of one frame: positions (M, 3), rotations (M, 3, 3) or None."""
    from pythonosc.osc_message_builder import OscMessageBuilder

    from motionprior.data.io.recording import rotations_to_quaternions

    b = OscMessageBuilder(FRAME_ADDRESS)
    b.add_arg(int(frame), "i")
    b.add_arg(float(send_time), "d")
    if rotations is None:
        values = np.asarray(positions, dtype=np.float64).ravel()
    else:
        quat = rotations_to_quaternions(np.asarray(rotations, dtype=np.float64))
        values = np.concatenate([positions, quat], axis=1).ravel()
    for v in values.tolist():
        b.add_arg(v, "d")
    return b.build().dgram


def end_message() -> bytes:
    from pythonosc.osc_message_builder import OscMessageBuilder

    return OscMessageBuilder(END_ADDRESS).build().dgram


def _mirror_quat(R: np.ndarray) -> np.ndarray:
    """(J, 3, 3) right-handed rotations -> (J, 4) x, y, z, w in the X-mirrored (Unity) frame."""
    from motionprior.data.io.recording import rotations_to_quaternions

    wxyz = rotations_to_quaternions(R)
    return np.stack([wxyz[:, 1], -wxyz[:, 2], -wxyz[:, 3], wxyz[:, 0]], axis=1)


def _osc_string(text: str) -> bytes:
    """An OSC string: UTF-8, NUL-terminated, padded to a multiple of 4 bytes."""
    b = text.encode() + b"\0"
    return b + b"\0" * (-len(b) % 4)


_ROOT_HEAD = _osc_string("/VMC/Ext/Root/Pos") + _osc_string(",sfffffff") + _osc_string("Hips")
_BONE_HEAD = {
    name: _osc_string("/VMC/Ext/Bone/Pos") + _osc_string(",sfffffff") + _osc_string(bone)
    for name, bone in UNITY_BONES.items()
}
_T_HEAD = _osc_string("/VMC/Ext/T") + _osc_string(",f")
_OK = _osc_string("/VMC/Ext/OK") + _osc_string(",i") + struct.pack(">i", 1)
_POSE_HEAD = _osc_string(POSE_ADDRESS) + _osc_string(",id")
_BUNDLE_HEAD = _osc_string("#bundle") + struct.pack(">Q", 1)  # time tag 1: immediately


def pose_bundle(
    frame: int, send_time: float, joints: list[str], local: np.ndarray, root: np.ndarray, t: float
) -> bytes:
    """The VMC-style OSC bundle of one pose: local (J, 3, 3), root (3,) metres.

    Encoded directly (the message heads are constant): python-osc's builders take ~2 ms for
    the 25 messages, a quarter of a 120 Hz frame; this takes ~0.1 ms (the test parses it back
    with python-osc)."""
    q = _mirror_quat(local).tolist()  # Python floats: struct packs numpy scalars slowly
    r = [float(v) for v in root]
    parts = [_ROOT_HEAD + struct.pack(">7f", -r[0], r[1], r[2], *q[0])]
    zero = (0.0, 0.0, 0.0)
    for j, name in enumerate(joints):
        head = _BONE_HEAD.get(name)
        if head is not None:
            parts.append(head + struct.pack(">7f", *zero, *q[j]))
    parts += [_T_HEAD + struct.pack(">f", t), _OK]
    parts.append(_POSE_HEAD + struct.pack(">id", int(frame), float(send_time)))
    return _BUNDLE_HEAD + b"".join(struct.pack(">i", len(m)) + m for m in parts)


@dataclass
class LiveResult:
    """What a live session did.

    frames: frames solved; dropped: frame indices never received (gaps); out_of_order:
    datagrams older than the last frame (ignored); latency_s: (F,) end-to-end, sender's
    send_time to the pose sent; solve_s: (F,) `step` alone; local (F, J, 3, 3), root (F, 3)
    the solved poses; frame_ids (F,).
    """

    frames: int = 0
    dropped: int = 0
    out_of_order: int = 0
    latency_s: list[float] = field(default_factory=list)
    solve_s: list[float] = field(default_factory=list)
    local: list[np.ndarray] = field(default_factory=list)
    root: list[np.ndarray] = field(default_factory=list)
    frame_ids: list[int] = field(default_factory=list)

    def summary(self) -> dict:
        lat = np.asarray(self.latency_s[1:] or self.latency_s) * 1e3  # warm frames
        solve = np.asarray(self.solve_s[1:] or self.solve_s) * 1e3
        if lat.size == 0:
            return {"frames": 0, "dropped": self.dropped}
        return {
            "frames": self.frames,
            "dropped": self.dropped,
            "out_of_order": self.out_of_order,
            "latency_median_ms": float(np.median(lat)),
            "latency_p95_ms": float(np.percentile(lat, 95)),
            "latency_max_ms": float(lat.max()),
            "solve_median_ms": float(np.median(solve)),
            "solve_p95_ms": float(np.percentile(solve, 95)),
        }


class LiveServer:
    """Receive frames on `listen`, solve each with `stream`, send the pose to `send`.

    stream: a StreamingReconstructor (its markerset fixes the message layout);
    orientations: frames carry quaternions (7 values per marker) rather than 3.
    """

    def __init__(
        self,
        stream,
        listen: tuple[str, int] = ("127.0.0.1", 9000),
        send: tuple[str, int] | None = ("127.0.0.1", 39539),
        orientations: bool = False,
    ):
        self.stream = stream
        self.M = stream.num_markers
        self.orientations = orientations
        self.joints = list(stream.skeleton.joint_names)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind(listen)
        self.address = self.sock.getsockname()
        self.send = send
        self.out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM) if send else None

    def close(self) -> None:
        self.sock.close()
        if self.out is not None:
            self.out.close()

    def _parse(self, dgram: bytes) -> tuple[int, float, np.ndarray, np.ndarray | None] | None:
        from pythonosc.osc_message import OscMessage, ParseError

        from motionprior.data.io.recording import quaternions_to_rotations

        try:
            msg = OscMessage(dgram)
        except ParseError:
            return None
        if msg.address == END_ADDRESS:
            raise StopIteration
        per = 7 if self.orientations else 3
        args = msg.params
        if msg.address != FRAME_ADDRESS or len(args) != 2 + per * self.M:
            return None
        vals = np.asarray(args[2:], dtype=np.float64).reshape(self.M, per)
        rot = quaternions_to_rotations(vals[:, 3:]) if self.orientations else None
        return int(args[0]), float(args[1]), vals[:, :3].copy(), rot

    def serve(
        self,
        max_frames: int | None = None,
        idle_timeout: float = 10.0,
        report_s: float = 0.0,
        log=print,
        view=None,
    ) -> LiveResult:
        """Solve frames until /motionprior/end, `max_frames`, or `idle_timeout` seconds
        without a datagram (after the first). Returns the LiveResult. view: a
        viz.rerun_view.LiveView each solved pose is logged to (after its pose is sent)."""
        res = LiveResult()
        last = None
        next_report = time.monotonic() + report_s if report_s else math.inf
        self.sock.settimeout(idle_timeout)
        while max_frames is None or res.frames < max_frames:
            try:
                dgram = self.sock.recv(65536)
            except TimeoutError:
                break
            try:
                parsed = self._parse(dgram)
            except StopIteration:
                break
            if parsed is None:
                continue
            k, sent, pos, rot = parsed
            if last is not None and k <= last:
                res.out_of_order += 1
                continue
            if last is not None:
                res.dropped += k - last - 1
            last = k
            f = self.stream.step(pos, rot)
            if self.out is not None:
                dg = pose_bundle(k, sent, self.joints, f.local_rotations, f.root_position, sent)
                self.out.sendto(dg, self.send)
            res.latency_s.append(time.monotonic() - sent)
            if view is not None:
                view.log(k, _joint_positions(self.stream.skeleton, f), pos)
            res.solve_s.append(f.latency_s)
            res.local.append(f.local_rotations)
            res.root.append(f.root_position)
            res.frame_ids.append(k)
            res.frames += 1
            if time.monotonic() >= next_report:
                s = res.summary()
                log(
                    f"frame {k}: latency median {s['latency_median_ms']:.2f} ms, p95 "
                    f"{s['latency_p95_ms']:.2f} ms; dropped {res.dropped}"
                )
                next_report += report_s
        return res


def _joint_positions(skeleton, frame) -> np.ndarray:
    """(J, 3) world joint positions of a solved StreamFrame (for the live view)."""
    import torch

    from motionprior.ops.kinematics import ForwardKinematics

    fk = ForwardKinematics(skeleton)
    with torch.no_grad():
        pos, _ = fk(
            torch.as_tensor(frame.root_position)[None], torch.as_tensor(frame.local_rotations)[None]
        )
    return pos[0].numpy()


def record_bvh(res: LiveResult, skeleton, fps: float, path: str | Path, name: str = "live"):
    """Write the solved frames of a LiveResult as BVH (the canonical body)."""
    from motionprior.data.io import save_bvh
    from motionprior.data.motion import Motion

    save_bvh(Motion(name, fps, skeleton, np.stack(res.root), np.stack(res.local)), path)


def _recon_config(name: str, window: int):
    import yaml

    from motionprior.data.paths import config_dir
    from motionprior.recon.reconstructor import ReconConfig

    path = config_dir() / "recon" / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in path.parent.glob("*.yaml"))
        raise ValueError(f"--recon {name}: no {path} (known: {known})")
    values = yaml.safe_load(path.read_text()) or {}
    return ReconConfig(**{**values, "window": window})


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--prior",
        required=True,
        help="a saved prior.pt (motionprior-fit's; prior_file= also works)",
    )
    ap.add_argument("--markerset", default="sparse6", help="conf/markerset/<name> (virtual)")
    ap.add_argument("--skeleton", help="a motion file of the subject (default: template body)")
    ap.add_argument("--listen", default="127.0.0.1:9000", help="host:port to receive frames on")
    ap.add_argument("--send", default="127.0.0.1:39539", help="host:port for the pose (VMC)")
    ap.add_argument("--orientations", action="store_true", help="frames carry quaternions")
    ap.add_argument("--fps", type=float, default=120.0, help="capture rate (for the BVH)")
    ap.add_argument("--recon", default="gn", help="solver config conf/recon/<name>.yaml")
    ap.add_argument("--max-iter", type=int, default=None, help="iteration budget per frame")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--frames", type=int, default=None, help="stop after this many frames")
    ap.add_argument("--idle-timeout", type=float, default=10.0, help="stop after idle seconds")
    ap.add_argument("--report", type=float, default=1.0, help="print figures every N seconds")
    ap.add_argument("--record", help="write the solved frames as BVH")
    ap.add_argument(
        "--rerun",
        nargs="?",
        const="",
        metavar="FILE.rrd",
        help="log each solved pose and its markers to rerun as it is solved: to FILE.rrd, or "
        "without FILE to a viewer (rerun-sdk, the `view` extra)",
    )
    from motionprior.cli.overrides import check_group, hydra_style

    flags = {f for a in ap._actions for f in a.option_strings}
    args = ap.parse_args(hydra_style(sys.argv[1:] if argv is None else argv, flags))
    import torch

    from motionprior.errors import ConfigError, InputError
    from motionprior.inputs import load_motion_file
    from motionprior.recon.markers import load_markerset
    from motionprior.recon.reconstructor import Reconstructor
    from motionprior.recon.stream import StreamingReconstructor
    from motionprior.recon.template import template_skeleton
    from motionprior.reconstruct import load_saved_prior

    torch.set_num_threads(max(1, args.threads))
    try:
        listen = _address(args.listen, "--listen")
        send = _address(args.send, "--send") if args.send else None
        check_group("--markerset", "markerset", args.markerset)
        check_group("--recon", "recon", args.recon)
        try:
            ms = load_markerset(args.markerset)
        except (KeyError, ValueError) as e:
            raise InputError(f"--markerset: {e.args[0] if e.args else e}") from None
        prior, feat, window, _ = load_saved_prior(args.prior)
        if args.skeleton:
            skeleton = load_motion_file(args.skeleton, "skeleton").canonical.skeleton
        else:
            skeleton, _ = template_skeleton()
            print("note: no --skeleton: the unscaled template body", file=sys.stderr)
        cfg = _recon_config(args.recon, window)
        rec = Reconstructor(feat, prior, ms, skeleton, cfg)
        stream = StreamingReconstructor(rec, skeleton, args.max_iter)
        server = LiveServer(stream, listen, send, args.orientations)
        view = None
        if args.rerun is not None:
            from motionprior.viz.rerun_view import LiveView

            view = LiveView(args.rerun, skeleton)
    except (ConfigError, ValueError, OSError, ImportError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    print(
        f"listening on {server.address[0]}:{server.address[1]} for {len(ms)} {ms.name} markers"
        f" ({'with' if args.orientations else 'no'} orientations); pose to {args.send}; {stream}",
        flush=True,
    )
    try:
        res = server.serve(
            args.frames, args.idle_timeout, args.report, lambda s: print(s, flush=True), view
        )
    except KeyboardInterrupt:
        res = None
    finally:
        server.close()
        if view is not None:
            view.close()
    if res is None or res.frames == 0:
        print("no frames received")
        return 0 if res is not None else 130
    s = res.summary()
    print(
        f"{s['frames']} frames: end-to-end latency median {s['latency_median_ms']:.2f} ms, p95 "
        f"{s['latency_p95_ms']:.2f} ms, max {s['latency_max_ms']:.2f} ms (solve p95 "
        f"{s['solve_p95_ms']:.2f} ms; frame interval {1e3 / args.fps:.2f} ms); dropped "
        f"{s['dropped']}, out of order {s['out_of_order']}"
    )
    if args.record:
        record_bvh(res, skeleton, args.fps, args.record)
        print(f"wrote {args.record}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
