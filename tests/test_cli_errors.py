"""Unknown group options and keys are one line with the choices and a did-you-mean, exit 2, in
every command (checked before Hydra composes: motionprior.cli.overrides); --help says what
the commands take."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from motionprior.cli.overrides import check_overrides, hydra_style
from motionprior.errors import ConfigError

CASES = {
    "prior=fancy": ["no such prior", "ksubspaces"],
    "markerset=sparse7": ["no such markerset", "did you mean sparse6?"],
    "data=dancing": ["no such data", "walking"],
    "dropuot=0.2": ["no option dropuot", "did you mean dropout?"],
    "recon.sigmap=0.01": ["no option recon.sigmap", "did you mean recon.sigma_p?"],
    "prior=fa,ppca,fency": ["fency", "no such prior"],
}


@pytest.mark.parametrize("override", list(CASES))
def test_reconstruct_overrides_checked(override):
    with pytest.raises(ConfigError) as info:
        check_overrides([override], "reconstruct")
    text = str(info.value)
    assert "\n" not in text and all(w in text for w in CASES[override]), text


@pytest.mark.parametrize("name", ["fit", "config"])
def test_fit_and_eval_overrides_checked(name):
    for bad, words in [("prior=fancy", "no such prior"), ("data.dbb=self", "data.db")]:
        with pytest.raises(ConfigError, match=words):
            check_overrides([bad], name)
    # good ones, a sweep, a new key, Hydra's own options and flags pass
    ok = ["prior=ppca", "data=golf", "data.db=whole", "+extra=1", "hydra.job.chdir=false"]
    check_overrides([*ok, "--cfg", "job", "-m", "prior=fa,ppca"], name)


def test_argparse_commands_take_the_hydra_spelling():
    flags = {"--prior", "--markerset", "--root"}
    got = hydra_style(["prior_file=p.pt", "markerset=sparse6", "data.root=/d", "x=1"], flags)
    assert got == ["--prior", "p.pt", "--markerset", "sparse6", "--root", "/d", "x=1"]


def run(module: str, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", module, *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)


@pytest.mark.parametrize(
    "module,args",
    [
        ("motionprior.cli.reconstruct", ["markerset=sparse7"]),
        ("motionprior.cli.fit", ["dropuot=0.2"]),
        ("motionprior.cli.evaluate", ["data=dancing"]),
        ("motionprior.cli.stream", ["prior_file=p.pt", "markerset=sparse7"]),
    ],
)
def test_commands_answer_in_one_line_exit_2(module, args):
    done = run(module, *args)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and ": error: " in lines[0], done.stderr
    assert "Traceback" not in done.stderr and "search path" not in done.stderr


def test_reconstruct_help_lists_the_inputs():
    text = run("motionprior.cli.reconstruct", "--help").stdout
    for word in (
        ".c3d",
        ".trc",
        "cmu41",
        "plugin_gait",
        "virtual=",
        "calibration_frames=",
        "preset=",
    ):
        assert word in text, word
    assert "runs/priors/fa-walking-self" not in text  # an example path fit never writes
