"""`motionprior-data download` adds what it fetched to a catalog (the data root's when the
files land inside it), so the commands can use the trials at once. The files come from a
local HTTP mirror of the shared CMU files (tests/test_download.py's)."""

from __future__ import annotations

from pathlib import Path

from test_download import _clean_env, mirror  # noqa: F401  (fixtures)

from motionprior.cli.data import main
from motionprior.data.catalog import Catalog


def download(mirror, root: Path, out: Path) -> int:  # noqa: F811
    args = ["download", "cmu", "--trials", "02_01,03_01", "--out", str(out), "--quiet"]
    return main([*args, "--root", str(root), "--base-url", mirror.url, "--retry-delay", "0.001"])


def test_download_adds_the_trials_to_the_data_roots_catalog(mirror, tmp_path, capsys):  # noqa: F811
    root = tmp_path / "data"
    assert download(mirror, root, root / "cmu") == 0
    assert "added 2 trials" in capsys.readouterr().out
    cat = Catalog.read(root)
    assert sorted(c.key for c in cat.clips) == ["cmu/02/02_01", "cmu/03/03_01"]
    walk = next(c for c in cat.clips if c.name == "02_01")
    assert walk.category == "walking" and walk.take == "cmu:02_01" and walk.skeleton == "cmu-asf"
    m = cat.load(walk)
    assert m.num_frames == walk.frames == 343  # counted in the file: the shipped catalog's count
    # a second run fetches nothing and adds nothing
    assert download(mirror, root, root / "cmu") == 0
    assert "added 0 trials" in capsys.readouterr().out
    assert len(Catalog.read(root)) == 2


def test_download_elsewhere_gets_its_own_catalog(mirror, tmp_path, capsys):  # noqa: F811
    out = tmp_path / "elsewhere"
    assert download(mirror, tmp_path / "data", out) == 0
    assert f"data.root={out}" in capsys.readouterr().out
    assert len(Catalog.read(out)) == 2 and not (tmp_path / "data" / "catalog.csv").exists()
