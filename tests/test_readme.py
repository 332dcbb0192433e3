"""README.md's commands, run in order in a temporary copy of the repository: every `bash` block
line (with the README's own quick options for the CLIs it lists) and every `python` block, so
the README cannot drift from the code. Not run, as the README says: `make` targets (each builds
.venv first and runs long) and lines marked [network], [server] or [long]."""

from __future__ import annotations

import os
import re
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
# the console scripts of pyproject.toml, as modules (the copy's code, not an installed one)
SCRIPTS = {
    "motionprior-data": "motionprior.cli.data",
    "motionprior-eval": "motionprior.cli.evaluate",
    "motionprior-tables": "motionprior.cli.tables",
    "motionprior-fit": "motionprior.cli.fit",
    "motionprior-view": "motionprior.cli.view",
    "motionprior-plot-kd": "motionprior.cli.plot_kd",
    "motionprior-reconstruct": "motionprior.cli.reconstruct",
    "motionprior-stream": "motionprior.cli.stream",
}
NOT_RUN = ("[network]", "[server]", "[long]")


def blocks(text: str) -> list[tuple[str, str]]:
    """(language, body) of every fenced block, in order."""
    return re.findall(r"^```(\w*)\n(.*?)^```", text, flags=re.S | re.M)


def commands(body: str) -> list[str]:
    """The command lines of a bash block: continuations joined, comments and blanks dropped."""
    out, current = [], ""
    for line in body.splitlines():
        if line.rstrip().endswith("\\"):
            current += line.rstrip()[:-1] + " "
            continue
        current += line
        if current.strip() and not current.lstrip().startswith("#"):
            out.append(current.strip())
        current = ""
    return out


def quick_options(text: str) -> dict[str, str]:
    """The README's table of quick options: command -> options."""
    rows = re.findall(r"^\| `(motionprior-[\w-]+)` \| `([^`]+)` \|$", text, flags=re.M)
    return dict(rows)


def runnable(cmd: str) -> bool:
    return not cmd.startswith("make ") and not any(tag in cmd for tag in NOT_RUN)


def with_quick(cmd: str, quick: dict[str, str]) -> str:
    """`cmd` with its quick options added before any trailing comment."""
    program = cmd.split()[0]
    if program not in quick:
        return cmd
    code, sep, comment = cmd.partition(" #")
    return f"{code.rstrip()} {quick[program]}{sep}{comment}"


def test_readme_parsing():
    text = README.read_text()
    quick = quick_options(text)
    assert set(quick) == {"motionprior-fit", "motionprior-eval", "motionprior-reconstruct"}
    cmds = [c for lang, body in blocks(text) if lang == "bash" for c in commands(body)]
    assert any(c.startswith("make table3") for c in cmds) and not runnable("make table3")
    assert any("replay_stream.py" in c for c in cmds)
    assert len(text.splitlines()) <= 150  # a README for users; measurements live in docs/
    assert with_quick("motionprior-fit prior=fa  # a comment", {"motionprior-fit": "x=1"}) == (
        "motionprior-fit prior=fa x=1 # a comment"
    )


@pytest.mark.slow
def test_readme_commands_run_in_order(tmp_path, data_dir):
    text = README.read_text()
    quick = quick_options(text)
    # the copy: the repository's files (no runs/, no .venv), with ../shared/data beside it
    repo = tmp_path / "repo"
    shutil.copytree(
        REPO,
        repo,
        ignore=shutil.ignore_patterns(".git", ".venv", "runs", "__pycache__", ".*_cache"),
    )
    before = {p.relative_to(repo) for p in repo.rglob("*")}
    (tmp_path / "shared").mkdir()
    (tmp_path / "shared" / "data").symlink_to(data_dir)  # read in place, not copied
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    shims = {name: f"-m {module}" for name, module in SCRIPTS.items()} | {"python": ""}
    for name, args in shims.items():
        shim = bin_dir / name
        shim.write_text(f'#!/bin/sh\nexec "{sys.executable}" {args} "$@"\n')
        shim.chmod(shim.stat().st_mode | stat.S_IEXEC)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("MOTIONPRIOR_", "HYDRA_"))}
    env.update(PYTHONPATH=str(repo), PATH=f"{bin_dir}{os.pathsep}{env['PATH']}")
    # the per-user folders (platformdirs) of this run alone; the data as the README exports it
    env.update(XDG_DATA_HOME=str(tmp_path / "xdg"), MOTIONPRIOR_DATA=str(tmp_path / "shared/data"))
    env.setdefault("OMP_NUM_THREADS", "1")

    ran = []
    for lang, body in blocks(text):
        if lang == "bash":
            for cmd in filter(runnable, commands(body)):
                cmd = with_quick(cmd, quick)
                done = subprocess.run(
                    ["bash", "-c", cmd], cwd=repo, env=env, capture_output=True, text=True
                )
                assert done.returncode == 0, f"{cmd}\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}"
                assert "Traceback" not in done.stderr, f"{cmd}\n{done.stderr[-3000:]}"
                ran.append(cmd)
        elif lang == "python":
            done = subprocess.run(
                [sys.executable, "-c", body], cwd=repo, env=env, capture_output=True, text=True
            )
            assert done.returncode == 0, f"{body}\n{done.stderr[-3000:]}"
            ran.append("python block")
    # what the commands promise exists, all of it under runs/ (git-ignored): running the
    # README leaves no untracked file
    assert (repo / "runs/fa-walking/prior.pt").is_file()
    assert (repo / "runs/take/metrics.json").is_file() and (repo / "runs/take.rrd").is_file()
    assert (repo / "runs/take_api.bvh").is_file() and (repo / "runs/quick/prior.pt").is_file()
    after = {p.relative_to(repo) for p in repo.rglob("*")}
    new = {p for p in after - before if p.parts[0] != "runs" and "__pycache__" not in p.parts}
    assert not new, sorted(map(str, new))
    assert sum(c.startswith("motionprior-") for c in ran) >= 5 and "python block" in ran
