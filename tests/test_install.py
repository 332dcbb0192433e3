"""The checkout installed NON-editable into a fresh venv works from another directory: every
console script's --help, a quick fit, a reconstruction from a recording (twice, from two
directories: the second finds the prior the first fitted), the one-call API, and one-line
errors. The installed copy is what runs (motionprior.__file__ in the fresh venv).

The fresh venv gets its dependencies from the running environment through a .pth file (the
running venv's site-packages, appended to sys.path; its own .pth files, such as an editable
install of this checkout, are not processed), so the install is the package alone: seconds.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CLIP = "TMoCo__InverseKinematics/bvh/02_01"
QUICK_FIT = ["data.db=self", "data.limit=4", "prior.n_components=4", "prior.max_iter=10"]
SCRIPTS = [
    "motionprior-data",
    "motionprior-eval",
    "motionprior-tables",
    "motionprior-fit",
    "motionprior-view",
    "motionprior-plot-kd",
    "motionprior-reconstruct",
    "motionprior-stream",
]


def _setuptools_ok() -> bool:
    """Whether the running environment has a setuptools that builds this pyproject (>= 77)."""
    try:
        major = int(version("setuptools").split(".")[0])
    except PackageNotFoundError:
        return False
    return major >= 77


def fresh_venv(tmp: Path) -> Path:
    """A venv at tmp/fresh with this checkout installed (not editable); returns its bin/."""
    src = tmp / "src"  # a clean copy: no stale build/ of an earlier install goes into the wheel
    shutil.copytree(
        REPO,
        src,
        ignore=shutil.ignore_patterns(
            ".git", ".venv", "runs", "build", "dist", "*.egg-info", "__pycache__", ".*_cache"
        ),
    )
    venv = tmp / "fresh"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (Path(site) / "_motionprior_deps.pth").write_text("\n".join(sorted(deps)) + "\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    # the build backend from the running environment (`make install` puts setuptools there);
    # else pip's isolated build fetches it
    offline = ["--no-build-isolation", "--no-index"] if _setuptools_ok() else []
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "--quiet", "--no-deps"]
        + [*offline, str(src)],
        check=True,
        env=env,
    )
    shutil.rmtree(src)  # nothing of the checkout is left to import by accident
    return venv / "bin"


def run(cmd: list[str], cwd: Path, env: dict, rc: int = 0) -> subprocess.CompletedProcess:
    done = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == rc, f"{cmd}\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}"
    assert "Traceback" not in done.stderr, f"{cmd}\n{done.stderr[-3000:]}"
    return done


@pytest.mark.slow
def test_non_editable_install_works_from_anywhere(tmp_path, data_dir):
    bin_dir = fresh_venv(tmp_path)
    py = str(bin_dir / "python")
    home = tmp_path / "xdg"  # the per-user folders (platformdirs) of this test alone
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "MOTIONPRIOR_"))}
    env.update(MOTIONPRIOR_DATA=str(data_dir), XDG_DATA_HOME=str(home), OMP_NUM_THREADS="1")
    env.pop("HYDRA_FULL_ERROR", None)
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()

    where = run([py, "-c", "import motionprior; print(motionprior.__file__)"], a, env).stdout
    assert Path(where.strip()).is_relative_to(tmp_path / "fresh"), where
    for name in SCRIPTS:
        assert run([str(bin_dir / name), "--help"], a, env).stdout.strip(), name

    # a quick fit: into the per-user runs folder, whatever the current directory
    run([str(bin_dir / "motionprior-fit"), *QUICK_FIT], a, env)
    prior = home / "motionprior" / "runs" / "priors" / "fa-walking-self" / "prior.pt"
    assert prior.is_file()
    assert not any(a.iterdir())  # nothing written into the current directory

    # a recording of a catalog clip, reconstructed and scored against the clip
    take = a / "take.csv"
    make = [py, str(REPO / "examples" / "make_recording.py"), "--clip", CLIP]
    run([*make, "--seconds", "1", "--orientations", "--out", str(take)], a, env)
    ref = data_dir / f"{CLIP}.bvh"
    out = run(
        [str(bin_dir / "motionprior-reconstruct"), f"markers={take}", f"prior_file={prior}"]
        + [f"reference={ref}", f"out={a / 'rec'}"],
        a,
        env,
    ).stdout
    assert (a / "rec" / "metrics.json").is_file() and "error:" in out

    # without prior_file the prior is fitted on catalog clips and cached per user: a run from
    # another directory loads it rather than fitting it again
    quick = ["data.db=self", "train.limit=3", "prior.n_components=4", "prior.max_iter=10"]
    recon = [str(bin_dir / "motionprior-reconstruct"), f"markers={take}", *quick]
    assert "  fitted" in run([*recon, f"out={a / 'r1'}"], a, env).stdout
    assert "loaded from cache" in run([*recon, f"out={b / 'r2'}"], b, env).stdout

    # the one-call API
    code = (
        "import motionprior\n"
        f"m = motionprior.reconstruct({str(take)!r}, prior={str(prior)!r})\n"
        "p = motionprior.Prior.load(" + repr(str(prior)) + ")\n"
        "print(m.local_rotations.shape, m.root_positions.shape, p.name, p.window)\n"
    )
    shown = run([py, "-c", code], b, env).stdout.strip().splitlines()[-1]
    assert shown == "(120, 22, 3, 3) (120, 3) fa 1", shown

    # a bad option: one line, exit 2
    bad = run([str(bin_dir / "motionprior-reconstruct"), "markerset=sparse7"], b, env, rc=2)
    assert bad.stderr.strip().count("\n") == 0 and "did you mean sparse6" in bad.stderr
