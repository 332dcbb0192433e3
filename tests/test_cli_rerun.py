"""The interactive 3D view (rerun): `motionprior-view --rerun FILE.rrd` and the live stream's
LiveView write .rrd files holding the reference, the reconstruction, the markers and the
per-joint error over time, read back with rerun's own reader (`rerun rrd print`)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

rr = pytest.importorskip("rerun", reason="rerun-sdk is not installed (the `view` extra)")

CLIP = "TMoCo__InverseKinematics/bvh/02_01.bvh"


def entities(rrd: Path) -> set[str]:
    """The entity paths of an .rrd file, as rerun's reader lists its chunks."""
    exe = Path(sys.executable).parent / "rerun"
    exe = str(exe) if exe.is_file() else shutil.which("rerun")
    assert exe, "rerun-sdk installs the `rerun` command beside python"
    done = subprocess.run(
        [exe, "rrd", "print", str(rrd)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return {
        line.split(" - ")[1].split()[0]
        for line in done.stdout.splitlines()
        if line.startswith("Chunk(") and " - " in line
    }


def test_view_rerun_writes_the_motions_markers_and_errors(data_dir, tmp_path):
    from motionprior.cli.view import main
    from motionprior.data.io import load_motion
    from motionprior.data.io.recording import Recording, write_recording
    from motionprior.data.retarget import to_canonical
    from motionprior.recon.markers import load_markerset, synthesize_markers

    clip = data_dir / CLIP
    # a second motion that differs: the clip's canonical retargeting, its arms bent further
    canon = to_canonical(load_motion(clip)).slice(0, 30)
    other = canon.slice(0, 30)
    j = other.skeleton.joint_names.index("l_elbow")
    bend = np.array([[1, 0, 0], [0, 0.8, -0.6], [0, 0.6, 0.8]])
    other.local_rotations = other.local_rotations.copy()
    other.local_rotations[:, j] = other.local_rotations[:, j] @ bend
    from motionprior.data.io import save_bvh

    save_bvh(canon, tmp_path / "ref.bvh")
    save_bvh(other, tmp_path / "rec.bvh")
    pos, rot = synthesize_markers(canon, load_markerset("sparse6"))
    pos[5:9, 2] = np.nan  # a missing burst
    write_recording(
        Recording(pos, rot, load_markerset("sparse6").names, canon.fps), tmp_path / "m.csv"
    )

    out = tmp_path / "view.rrd"
    args = [str(tmp_path / "ref.bvh"), str(tmp_path / "rec.bvh"), "--labels", "reference,recon"]
    assert main([*args, "--markers", str(tmp_path / "m.csv"), "--rerun", str(out)]) == 0
    assert out.stat().st_size > 0
    found = entities(out)
    for part in ("reference", "recon"):
        assert {f"/world/{part}/joints", f"/world/{part}/bones"} <= found
    assert {"/world/markers", "/error/mean_cm", "/error/joints/l_wrist"} <= found
    assert "/error/joints/pelvis" in found  # every joint's series, zero or not


def test_view_needs_an_output(capsys):
    from motionprior.cli.view import main

    assert main(["a.bvh"]) == 1
    assert "--rerun" in capsys.readouterr().err


def test_live_view_logs_each_pose(data_dir, tmp_path):
    from motionprior.data.io import load_motion
    from motionprior.data.retarget import to_canonical
    from motionprior.viz.compare import joint_positions
    from motionprior.viz.rerun_view import LiveView

    m = to_canonical(load_motion(data_dir / CLIP)).slice(0, 5)
    view = LiveView(tmp_path / "live.rrd", m.skeleton)
    pos = joint_positions(m)
    for t in range(5):
        view.log(t, pos[t], pos[t, :6])
    view.close()
    assert {"/world/live/joints", "/world/live/bones", "/world/markers"} <= entities(
        tmp_path / "live.rrd"
    )


def test_live_server_logs_each_solved_pose(walks, tmp_path):
    """LiveServer.serve(view=...) (motionprior-stream --rerun): every solved frame's pose and
    markers reach the .rrd, on the frame timeline."""
    import socket
    import threading

    import yaml

    from motionprior.cli.stream import LiveServer, end_message, frame_message
    from motionprior.data.paths import config_dir
    from motionprior.recon.markers import load_markerset, synthesize_markers
    from motionprior.recon.reconstructor import ReconConfig, Reconstructor
    from motionprior.recon.stream import StreamingReconstructor
    from motionprior.viz.rerun_view import LiveView

    feat, prior, test = walks
    ms = load_markerset("sparse6")
    pos, rot = synthesize_markers(test.slice(0, 8), ms)
    gn = yaml.safe_load((config_dir() / "recon" / "gn.yaml").read_text())
    rec = Reconstructor(feat, prior, ms, test.skeleton, ReconConfig(**{**gn, "window": 1}))
    server = LiveServer(StreamingReconstructor(rec, test.skeleton), ("127.0.0.1", 0), None, True)
    view = LiveView(tmp_path / "live.rrd", test.skeleton)
    out = {}
    thread = threading.Thread(target=lambda: out.setdefault("r", server.serve(5, 10, view=view)))
    thread.start()
    send = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for k in range(len(pos)):
        send.sendto(frame_message(k, 0.0, pos[k], rot[k]), server.address)
    send.sendto(end_message(), server.address)
    thread.join(60)
    server.close()
    send.close()
    view.close()
    assert out["r"].frames == 5  # max_frames
    assert {"/world/live/joints", "/world/live/bones", "/world/markers"} <= entities(
        tmp_path / "live.rrd"
    )
