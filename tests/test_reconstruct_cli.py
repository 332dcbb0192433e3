"""motionprior-reconstruct end to end: a recording with missing samples, a motion file on its
own rig, a saved prior, and one-line errors for bad inputs."""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from motionprior.data.io import load_motion
from motionprior.data.io.recording import Recording, read_recording, write_recording
from motionprior.data.paths import config_dir
from motionprior.data.retarget import build_tpose, to_canonical
from motionprior.data.rigs import load_rig
from motionprior.recon.markers import load_markerset
from motionprior.reconstruct import reconstruct as run
from motionprior.viz import joint_positions
from tests.samples import quick_prior

REPO = Path(__file__).resolve().parents[1]
# a held-out Bandai walk (the prior trains on the first eight other Bandai walks)
HELD_OUT = (
    "BandaiNamcoResearchInc__Bandai-Namco-Research-Motiondataset/"
    "Bandai-Namco-Research-Motiondataset-1/data/dataset-1_walk_normal_001"
)
# a CMU walk on another rig (31 joints), with a T-pose first frame
CMU_BVH = (
    "Arcadia-Liu__Real-Motion-Capture-Data-to-Cartoon/Assets/Artworks/Animations/"
    "BVH_Motions/HappyStartWalk_1.bvh"
)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    """One runs/ folder for the module: the prior is fitted once, then loaded from its cache."""
    return tmp_path_factory.mktemp("runs")


def small_prior(data_dir: Path, runs: Path) -> list[str]:
    """Overrides for a quick prior: FA, K=4, d=4, on eight Bandai walks at 30 Hz."""
    return quick_prior(data_dir, runs)


def env() -> dict:
    e = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    e["PYTHONPATH"] = str(REPO)
    return e


def cli(*overrides: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "motionprior.cli.reconstruct", *overrides],
        cwd=REPO,
        env=env(),
        capture_output=True,
        text=True,
        timeout=300,
    )


def example(name: str):
    """Import examples/<name>.py as a module."""
    spec = importlib.util.spec_from_file_location(name, REPO / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def ok(res: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    assert res.returncode == 0, res.stdout + res.stderr
    assert "Traceback" not in res.stderr
    return res


def test_recording_with_missing_bursts_reconstructs(data_dir, runs, tmp_path, capsys):
    """make_recording (sparse6 positions only, 20% of samples missing in bursts) -> CSV ->
    motionprior-reconstruct -> a BVH as long as the recording, no NaN, and an error within 1.75x
    of the complete recording's (same prior: fitted from the catalog, then saved and reused)."""
    holes, full = tmp_path / "holes.csv", tmp_path / "full.npz"
    script = example("make_recording")  # its main(), in process: one Python start less
    args = ["--data", str(data_dir), "--clip", HELD_OUT, "--fps", "30", "--seconds", "3"]
    assert (
        script.main([*args, "--dropout", "0.2", "--burst", "6", "--seed", "1", "--out", str(holes)])
        == 0
    )
    assert script.main([*args, "--out", str(full)]) == 0
    rec = read_recording(holes)
    assert rec.rotations is None and rec.names == load_markerset("sparse6").names
    frac = rec.missing().mean()
    assert 0.15 <= frac <= 0.25, frac
    # bursts: most missing samples have a missing neighbour in time
    miss = rec.missing()
    assert (miss[1:] & miss[:-1]).sum() > 0.6 * miss.sum()

    reference = data_dir / f"{HELD_OUT}.bvh"
    out_holes = tmp_path / "out_holes"
    res = ok(
        cli(
            f"markers={holes}",
            f"reference={reference}",
            f"out={out_holes}",
            *small_prior(data_dir, runs),
        )
    )
    m_holes = json.loads((out_holes / "metrics.json").read_text())
    assert HELD_OUT in m_holes["held_out"] and m_holes["train_clips"] == 8
    assert abs(m_holes["missing_fraction"] - frac) < 1e-9

    # the same prior as a saved prior file (the layout motionprior-fit writes)
    cache = runs / "cache" / "priors"
    key = m_holes["key"]
    meta = json.loads((cache / f"{key}.json").read_text())
    saved = tmp_path / "prior"
    saved.mkdir()
    shutil.copy(cache / f"{key}.prior", saved / "prior.pt")
    (saved / "featurizer.json").write_text(
        json.dumps({"featurizer": meta["featurizer"], "window": 1, "data": meta["data"]})
    )
    out_full = tmp_path / "out_full"
    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        cfg = compose(
            "reconstruct",
            overrides=[
                f"markers={full}",
                f"reference={reference}",
                f"prior_file={saved / 'prior.pt'}",
                f"out={out_full}",
                f"data.root={data_dir}",
                "progress=false",
            ],
        )
    run(cfg)
    m_full = json.loads((out_full / "metrics.json").read_text())
    assert m_full["missing_fraction"] == 0 and m_full["prior_file"] == str(saved / "prior.pt")

    motion = load_motion(out_holes / "reconstruction.bvh")
    assert motion.num_frames == rec.num_frames == 90 and motion.fps == 30
    assert np.isfinite(motion.local_rotations).all() and np.isfinite(motion.root_positions).all()
    with capsys.disabled():  # shown with -s, whatever the test captured
        print(
            f"\nheld-out walk, sparse6 positions only: complete {m_full['err_deg']:.2f} deg "
            f"{m_full['err_cm']:.2f} cm; {100 * frac:.0f}% missing in bursts "
            f"{m_holes['err_deg']:.2f} deg {m_holes['err_cm']:.2f} cm (ratio "
            f"{m_holes['err_deg'] / m_full['err_deg']:.2f} deg, "
            f"{m_holes['err_cm'] / m_full['err_cm']:.2f} cm)"
        )
    # Gauss-Newton (the default) on this take: complete 10.3 deg, 21% missing 16.0 deg (1.56x);
    # L-BFGS, which stops short of the MAP, 22.3 and 23.3 deg: the ratio grows because the
    # complete take got better, so the holes are bounded by the ratio and absolutely
    assert m_holes["err_deg"] <= 1.75 * m_full["err_deg"] and m_holes["err_deg"] < 20
    assert m_full["err_deg"] < 30 and m_full["err_cm"] < 10
    assert "reconstructing 90 frames" in res.stdout

    # the same recording replayed in real time through the streaming API (one second of it)
    replay = example("replay_stream")
    streamed = tmp_path / "streamed.bvh"
    capsys.readouterr()
    argv = [str(holes), "--prior", str(saved / "prior.pt"), "--skeleton", str(reference)]
    assert replay.main([*argv, "--seconds", "1", "--max-iter", "5", "--out", str(streamed)]) == 0
    report = capsys.readouterr().out
    with capsys.disabled():
        print(report)
    assert "latency: median" in report and "kept up after the first second:" in report
    assert load_motion(streamed).num_frames == 30


def test_input_motion_writes_canonical_native_and_metrics(data_dir, runs, tmp_path):
    out = tmp_path / "out"
    bvh = data_dir / CMU_BVH
    ok(
        cli(
            f"input={bvh}",
            "max_seconds=2",
            "video=true",
            "video_seconds=0.5",
            f"out={out}",
            *small_prior(data_dir, runs),
        )
    )
    for name in ("reconstruction.bvh", "reconstruction_native.bvh", "metrics.json"):
        assert (out / name).is_file(), name
    assert (out / "reconstruction.gif").stat().st_size > 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["frames"] == 60 and m["fps"] == 30 and m["markerset"] == "sparse6"
    assert 0 < m["err_deg"] < 45 and m["err_cm"] < 15 and "l_knee" in m["per_joint_deg"]
    assert m["solver"]["iterations_per_frame"] > 0 and m["solver"]["median_ms"] > 0
    canon = load_motion(out / "reconstruction.bvh")
    native = load_motion(out / "reconstruction_native.bvh")
    assert canon.skeleton.num_joints == 22 and native.skeleton.num_joints == 31
    assert canon.num_frames == native.num_frames == 60
    original = load_motion(bvh)
    assert native.skeleton.joint_names == original.skeleton.joint_names
    # the native file is the same motion: retargeted back, it lands on the canonical one
    rig = load_rig("cmu-bvh-31")
    back = to_canonical(native, tpose=build_tpose(rig, native))
    gap = np.linalg.norm(joint_positions(back) - joint_positions(canon), axis=-1)
    # to millimetres: the native rig's unmapped upper neck keeps the clip's mean rotation
    assert gap.max() < 5e-3, gap.max()


def test_recording_without_reference_uses_a_scaled_template(data_dir, runs, tmp_path, capsys):
    """run(cfg) in process: no reference, no metrics; the body is the template, scaled."""
    rec = Recording(*_synthetic_markers(data_dir), 30.0)
    path = write_recording(rec, tmp_path / "take.csv", units="cm")
    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        cfg = compose(
            "reconstruct",
            overrides=[
                f"markers={path}",
                "max_seconds=0.3",
                "video=true",
                f"out={tmp_path / 'out'}",
                *small_prior(data_dir, runs),
            ],
        )
    summary = run(cfg)
    assert set(summary["outputs"]) == {"bvh", "video"} and "metrics" not in summary
    assert (tmp_path / "out" / "reconstruction.gif").stat().st_size > 0  # with the markers
    assert not (tmp_path / "out" / "metrics.json").exists()
    assert "template body scaled by" in capsys.readouterr().out
    motion = load_motion(tmp_path / "out" / "reconstruction.bvh")
    assert motion.num_frames == 9 and np.isfinite(motion.local_rotations).all()


def _synthetic_markers(data_dir: Path):
    from motionprior.data.catalog import Catalog
    from motionprior.recon.markers import synthesize_markers

    cat = Catalog.read(data_dir)
    clip = next(c for c in cat.clips if c.key == HELD_OUT)
    ms = load_markerset("sparse6")
    pos, rot = synthesize_markers(cat.load(clip, fps=30).slice(0, 12), ms)
    return pos, rot, ms.names


def bad_files(tmp_path: Path) -> dict[str, Path]:
    files = {
        "truncated": tmp_path / "truncated.bvh",
        "bad_csv": tmp_path / "bad.csv",
        "wrong_names": tmp_path / "names.npz",
        "not_zip": tmp_path / "junk.npz",
        "text": tmp_path / "clip.txt",
    }
    files["truncated"].write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    files["bad_csv"].write_text(
        "# motionprior markers v1 fps=30 units=m\nframe,time,head.px,head.py,head.pz\n0,0,1,2,x\n"
    )
    names = Recording(np.zeros((3, 2, 3)), None, ["head", "nose"], 30)
    write_recording(names, files["wrong_names"])
    files["not_zip"].write_bytes(b"junk")
    files["text"].write_text("hello")
    return files


def test_bad_inputs_exit_with_one_line(data_dir, runs, tmp_path):
    """The command line: a non-zero exit and one line on stderr, no traceback."""
    f = bad_files(tmp_path)
    base = [f"data.root={data_dir}", f"paths.runs={runs}", f"out={tmp_path / 'out'}"]
    cases = {
        "missing file": ([f"input={tmp_path / 'nope.bvh'}"], "no such file"),
        "bad recording": ([f"markers={f['bad_csv']}"], f"{f['bad_csv']}:3: column 5 (head.pz)"),
    }
    procs = {  # in parallel: most of each run is Python importing torch
        name: subprocess.Popen(
            [sys.executable, "-m", "motionprior.cli.reconstruct", *args, *base],
            cwd=REPO,
            env=env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for name, (args, _) in cases.items()
    }
    for name, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=120)
        lines = stderr.strip().splitlines()
        assert proc.returncode != 0, name
        assert "Traceback" not in stdout + stderr, (name, stderr)
        assert len(lines) == 1, (name, stderr)
        assert lines[0].startswith("motionprior-reconstruct: error: "), (name, lines)
        assert cases[name][1] in lines[0], (name, lines[0])


def test_bad_inputs_raise_input_errors(data_dir, runs, tmp_path):
    """run(cfg): every other bad input is an InputError (what main() prints in one line)."""
    from motionprior.errors import InputError

    f = bad_files(tmp_path)
    rec = tmp_path / "ok.csv"
    write_recording(Recording(*_synthetic_markers(data_dir), 30.0), rec)
    base = [f"data.root={data_dir}", f"paths.runs={runs}", f"out={tmp_path / 'out'}"]
    cases = {
        "unknown type": ([f"input={f['text']}"], "unknown motion file type '.txt'"),
        "truncated bvh": ([f"input={f['truncated']}"], f"{f['truncated']}:4"),
        "marker names": (
            [f"markers={f['wrong_names']}"],
            "lacks ['pelvis', 'l_wrist', 'r_wrist', 'l_ankle', 'r_ankle'] and has ['nose']",
        ),
        "markerset hint": ([f"markers={rec}", "markerset=full18"], "markerset=sparse6 has exactly"),
        "not an npz": ([f"markers={f['not_zip']}"], "not a readable NPZ"),
        "no input": ([], "give exactly one input"),
        "two inputs": ([f"markers={rec}", f"input={f['text']}"], "give exactly one input"),
        "missing prior": ([f"markers={rec}", f"prior_file={tmp_path / 'prior.pt'}"], "no such"),
        "no featurizer": ([f"markers={rec}", f"prior_file={f['text']}"], "featurizer.json"),
        "unknown rig": ([f"input={data_dir / CMU_BVH}", "rig_label=nope"], "unknown rig 'nope'"),
        "dropout": ([f"markers={rec}", "dropout=1.5"], "dropout must be in [0, 1)"),
        "up axis": ([f"markers={rec}", "markers_up=x"], "markers_up must be y or z"),
        "short reference": (
            [f"markers={rec}", f"reference={f['truncated']}"],
            f"{f['truncated']}:4",
        ),
        "no clips": ([f"markers={rec}", "train.skeleton=nope"], "no training clips"),
    }
    for name, (args, words) in cases.items():
        with initialize_config_dir(str(config_dir()), version_base="1.3"):
            cfg = compose("reconstruct", overrides=[*args, *base])
        with pytest.raises(InputError) as info:
            run(cfg)
        assert words in str(info.value), (name, str(info.value))
        assert "\n" not in str(info.value), name
