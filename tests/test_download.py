"""`motionprior-data download cmu` against a local HTTP mirror of the shared CMU files.

The mirror is a real ThreadingHTTPServer on 127.0.0.1 serving the shared data read-only in the
CMU site's per-subject layout (`/subjects/02/02_01.amc`); nothing reaches the real CMU server.
Per-test overrides make single paths misbehave (503, dropped connection, garbage).
"""

from __future__ import annotations

import re
import socket
import threading
from collections.abc import Callable, Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from motionprior.data import cmu, download
from motionprior.data.io import load_motion

SUBJECTS_REL = Path("cyun9601__CMU-MOCAP-Data/data/CMU/asfamc/subjects")
_PATH_RE = re.compile(r"^/subjects/(\d{2,3}/\d{2,3}(?:_\d{2})?\.(?:asf|amc))$")

Override = Callable[[BaseHTTPRequestHandler, bytes], None]


class Mirror:
    """State of one local server: its URL, the paths requested, and per-path overrides."""

    def __init__(self, root: Path, port: int):
        self.root = root
        self.url = f"http://127.0.0.1:{port}/subjects/"
        self.requests: list[str] = []
        self.overrides: dict[str, Override] = {}
        self.lock = threading.Lock()

    def count(self, rel: str) -> int:
        return self.requests.count(f"/subjects/{rel}")

    def body(self, rel: str) -> bytes:
        return (self.root / rel).read_bytes()


def _handler_for(mirror: Mirror) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        def log_message(self, format: str, *args: object) -> None:  # keep pytest output clean
            pass

        def do_GET(self) -> None:
            with mirror.lock:
                mirror.requests.append(self.path)
            m = _PATH_RE.match(self.path)
            # Only the layout's names map to files: no way out of the shared folder.
            file = mirror.root / m.group(1) if m else None
            if file is None or not file.is_file():
                self.send_error(404, "not found")
                return
            body = file.read_bytes()
            override = mirror.overrides.get(self.path)
            if override is not None:
                override(self, body)
                return
            serve(self, body)

    return Handler


def serve(h: BaseHTTPRequestHandler, body: bytes, *, length: bool = True) -> None:
    h.send_response(200)
    h.send_header("Content-Type", "application/octet-stream")
    if length:
        h.send_header("Content-Length", str(len(body)))
    h.end_headers()
    h.wfile.write(body)


def fail_first(n: int, status: int = 503) -> Override:
    """An override answering `status` to the first `n` requests, then the file."""
    seen = [0]

    def override(h: BaseHTTPRequestHandler, body: bytes) -> None:
        seen[0] += 1
        if seen[0] <= n:
            h.send_error(status, "try again later")
        else:
            serve(h, body)

    return override


def drop_midway(times: int | None = None) -> Override:
    """Announce the full Content-Length, send half the body, hang up (`times` times, or always)."""
    seen = [0]

    def override(h: BaseHTTPRequestHandler, body: bytes) -> None:
        seen[0] += 1
        if times is not None and seen[0] > times:
            serve(h, body)
            return
        h.send_response(200)
        h.send_header("Content-Length", str(len(body)))
        h.end_headers()
        h.wfile.write(body[: len(body) // 2])
        h.wfile.flush()
        h.close_connection = True

    return override


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    # A proxy or mirror setting of the developer's shell must not redirect 127.0.0.1 requests.
    for var in ("http_proxy", "HTTP_PROXY", "https_proxy", "HTTPS_PROXY", "all_proxy"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("no_proxy", "127.0.0.1,localhost")
    monkeypatch.delenv(download.BASE_URL_ENV, raising=False)


@pytest.fixture
def mirror(data_dir: Path) -> Iterator[Mirror]:
    root = data_dir / SUBJECTS_REL
    assert (root / "02" / "02_01.amc").is_file(), f"shared CMU files missing under {root}"
    server = ThreadingHTTPServer(("127.0.0.1", 0), BaseHTTPRequestHandler)
    state = Mirror(root, server.server_address[1])
    server.RequestHandlerClass = _handler_for(state)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05})
    thread.daemon = True
    thread.start()
    try:
        yield state
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=5)


@pytest.fixture
def closed_port() -> int:
    """A local port with nothing listening (bound once, then released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cli(*args: str | Path) -> int:
    """Run the command with fast retries (tests must not sleep for seconds)."""
    return download.main(["cmu", "--retry-delay", "0.001", *map(str, args)])


def leftovers(out: Path) -> list[Path]:
    """Temporary download files left anywhere under `out`."""
    return [p for p in out.rglob("*") if p.name.startswith(".") or p.suffix == ".part"]


# ---------------------------------------------------------------------------------------------


def test_downloads_are_byte_identical_and_load(mirror: Mirror, tmp_path: Path) -> None:
    out = tmp_path / "cmu"
    rc = cli("--trials", "02_01,02_02,03_01", "--out", out, "--base-url", mirror.url, "--quiet")
    assert rc == 0
    rels = ["02/02.asf", "02/02_01.amc", "02/02_02.amc", "03/03.asf", "03/03_01.amc"]
    for rel in rels:
        assert (out / rel).read_bytes() == mirror.body(rel), rel
    assert sorted(mirror.requests) == sorted(f"/subjects/{r}" for r in rels)
    frames = {
        t: load_motion(out / t.split("_")[0] / f"{t}.amc").num_frames
        for t in ("02_01", "02_02", "03_01")
    }
    assert frames == {"02_01": 343, "02_02": 298, "03_01": 432}
    assert leftovers(out) == []


def test_second_run_skips_everything_without_requests(
    mirror: Mirror, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmu"
    assert cli("--trials", "02_01,03_01", "--out", out, "--base-url", mirror.url, "--quiet") == 0
    mirror.requests.clear()
    capsys.readouterr()
    assert cli("--trials", "02_01,03_01", "--out", out, "--base-url", mirror.url) == 0
    assert mirror.requests == []
    text = capsys.readouterr().out
    assert (
        sum(ln.startswith("skip ") and "(already present)" in ln for ln in text.splitlines()) == 4
    )
    assert "0 fetched" in text and "4 already present" in text


def test_missing_trials_are_reported_and_others_arrive(
    mirror: Mirror, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmu"
    rc = cli(
        "--trials", "02_01,02_04,99_99,03_01", "--out", out, "--base-url", mirror.url, "--quiet"
    )
    assert rc != 0
    err = capsys.readouterr().err
    assert f"trial 02_04 not found at {mirror.url}02/02_04.amc" in err
    assert f"trial 99_99 not found at {mirror.url}99/99_99.amc" in err
    assert f"skeleton 99 not found at {mirror.url}99/99.asf" in err
    assert "download incomplete" in err and "Traceback" not in err
    assert (out / "02/02_01.amc").read_bytes() == mirror.body("02/02_01.amc")
    assert (out / "03/03_01.amc").read_bytes() == mirror.body("03/03_01.amc")
    assert not (out / "02/02_04.amc").exists()
    assert mirror.count("02/02_04.amc") == 1  # a 404 is final: no retries


def test_503_is_retried_then_succeeds(mirror: Mirror, tmp_path: Path) -> None:
    out = tmp_path / "cmu"
    mirror.overrides["/subjects/02/02_01.amc"] = fail_first(2, 503)
    rc = cli("--trials", "02_01", "--out", out, "--base-url", mirror.url, "--quiet")
    assert rc == 0
    assert mirror.count("02/02_01.amc") == 3
    assert (out / "02/02_01.amc").read_bytes() == mirror.body("02/02_01.amc")


def test_persistent_503_gives_up_after_the_retries(
    mirror: Mirror, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmu"
    mirror.overrides["/subjects/02/02_01.amc"] = fail_first(100, 503)
    rc = cli(
        "--trials", "02_01", "--out", out, "--base-url", mirror.url, "--retries", "2", "--quiet"
    )
    assert rc == 1
    assert mirror.count("02/02_01.amc") == 3
    assert "HTTP 503" in capsys.readouterr().err
    assert not (out / "02/02_01.amc").exists()


def test_backoff_doubles_the_delay(mirror: Mirror, tmp_path: Path) -> None:
    mirror.overrides["/subjects/02/02.asf"] = fail_first(100, 500)
    job = download.plan([], ["02"], mirror.url, tmp_path)[0]
    delays: list[float] = []
    with pytest.raises(download.DownloadError, match="HTTP 500"):
        download.fetch(job, retries=3, retry_delay=0.5, sleep=delays.append)
    assert delays == [0.5, 1.0, 2.0]


def test_dropped_connection_leaves_no_partial_file(
    mirror: Mirror, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmu"
    mirror.overrides["/subjects/02/02_01.amc"] = drop_midway()
    rc = cli(
        "--trials",
        "02_01,02_02",
        "--out",
        out,
        "--base-url",
        mirror.url,
        "--retries",
        "1",
        "--quiet",
    )
    assert rc == 1
    assert "connection closed after" in capsys.readouterr().err
    assert not (out / "02/02_01.amc").exists()
    assert leftovers(out) == []
    assert (out / "02/02_02.amc").read_bytes() == mirror.body("02/02_02.amc")
    assert mirror.count("02/02_01.amc") == 2


def test_dropped_connection_is_retried(mirror: Mirror, tmp_path: Path) -> None:
    out = tmp_path / "cmu"
    mirror.overrides["/subjects/02/02_01.amc"] = drop_midway(times=1)
    assert cli("--trials", "02_01", "--out", out, "--base-url", mirror.url, "--quiet") == 0
    assert (out / "02/02_01.amc").read_bytes() == mirror.body("02/02_01.amc")
    assert leftovers(out) == []


def test_no_content_length_still_downloads(mirror: Mirror, tmp_path: Path) -> None:
    out = tmp_path / "cmu"
    mirror.overrides["/subjects/03/03_01.amc"] = lambda h, body: serve(h, body, length=False)
    assert cli("--trials", "03_01", "--out", out, "--base-url", mirror.url) == 0
    assert (out / "03/03_01.amc").read_bytes() == mirror.body("03/03_01.amc")


@pytest.mark.parametrize("quiet", [True, False])
def test_unreachable_server_gives_one_clear_line(
    closed_port: int, tmp_path: Path, capsys: pytest.CaptureFixture[str], quiet: bool
) -> None:
    base = f"http://127.0.0.1:{closed_port}/"
    out = tmp_path / "cmu"
    rc = cli(
        "--trials", "02_01,03_01", "--out", out, "--base-url", base, *(["--quiet"] if quiet else [])
    )
    assert rc != 0
    captured = capsys.readouterr()
    text = captured.out + captured.err
    assert "Traceback" not in text
    line = f"cannot reach {base}: "
    assert text.count(line) == 1
    [msg] = [ln for ln in captured.err.splitlines() if line in ln]
    assert msg.endswith("(offline? set --base-url or MOTIONPRIOR_CMU_URL to a mirror)")
    assert "refused" in msg.lower()
    if quiet:
        assert captured.err.strip() == msg.strip()
    assert not out.exists() or not any(out.rglob("*"))


def test_base_url_from_environment(
    mirror: Mirror, tmp_path: Path, closed_port: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(download.BASE_URL_ENV, mirror.url.rstrip("/"))  # no slash: still works
    assert cli("--trials", "02_01", "--out", tmp_path / "a", "--quiet") == 0
    assert (tmp_path / "a/02/02_01.amc").is_file()
    # --base-url wins over the environment.
    monkeypatch.setenv(download.BASE_URL_ENV, f"http://127.0.0.1:{closed_port}/")
    assert (
        cli("--trials", "02_02", "--out", tmp_path / "b", "--base-url", mirror.url, "--quiet") == 0
    )
    assert (tmp_path / "b/02/02_02.amc").is_file()


@pytest.mark.parametrize("bad", ["2_1", "02-01", "0201", "02_1", "1234_01", "ab_cd", "02_01.amc"])
def test_bad_trial_ids_are_rejected(
    mirror: Mirror, tmp_path: Path, capsys: pytest.CaptureFixture[str], bad: str
) -> None:
    rc = cli("--trials", f"02_01,{bad}", "--out", tmp_path, "--base-url", mirror.url)
    assert rc == 2
    err = capsys.readouterr().err
    assert "bad trial id" in err and repr(bad) in err and "e.g. 02_01" in err
    assert "Traceback" not in err
    assert mirror.requests == []


def test_other_usage_errors(
    mirror: Mirror, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli("--list", "nope", "--out", tmp_path, "--base-url", mirror.url) == 2
    err = capsys.readouterr().err
    assert "unknown trial list 'nope'" in err and "paper" in err and "small" in err
    assert cli("--subjects", "2", "--out", tmp_path, "--base-url", mirror.url) == 2
    assert "bad subject id '2'" in capsys.readouterr().err
    assert cli("--out", tmp_path, "--base-url", mirror.url) == 2
    assert "nothing to download" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # --out is required
        download.main(["cmu", "--trials", "02_01"])
    assert exc.value.code == 2
    assert mirror.requests == []


def test_dry_run_lists_files_and_fetches_nothing(
    mirror: Mirror, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmu"
    assert cli("--list", "small", "--dry-run", "--out", out, "--base-url", mirror.url) == 0
    lines = capsys.readouterr().out.splitlines()
    small = download.trial_list("small")
    assert len(small) == 4
    fetch_lines = [ln for ln in lines if ln.startswith("fetch ")]
    assert len(fetch_lines) == 8  # one ASF + one AMC per trial: four subjects
    for t in small:
        s = t.split("_")[0]
        assert f"fetch {mirror.url}{s}/{t}.amc -> {out / s / (t + '.amc')}" in lines
        assert f"fetch {mirror.url}{s}/{s}.asf -> {out / s / (s + '.asf')}" in lines
    assert mirror.requests == []
    assert not out.exists()


def test_dry_run_combines_lists_and_trials_and_marks_present(
    mirror: Mirror, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmu"
    assert cli("--trials", "02_01", "--out", out, "--base-url", mirror.url, "--quiet") == 0
    capsys.readouterr()
    rc = cli(
        "--list",
        "small",
        "--trials",
        "02_01,02_02,02_01",
        "--dry-run",
        "--out",
        out,
        "--base-url",
        mirror.url,
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert text.count("02_01.amc") == 1  # in both --list small and --trials: once
    assert f"skip  {out / '02' / '02_01.amc'} (present)" in text
    assert f"fetch {mirror.url}02/02_02.amc" in text
    assert "dry run: 7 file(s) to fetch, 2 present (5 trial(s), 4 subject(s))" in text


def test_unparseable_amc_is_reported_and_deleted(
    mirror: Mirror, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    garbage = b"<html><body>maintenance</body></html>\n"
    mirror.overrides["/subjects/02/02_01.amc"] = lambda h, body: serve(h, garbage)
    out = tmp_path / "cmu"
    rc = cli("--trials", "02_01,02_02", "--out", out, "--base-url", mirror.url, "--quiet")
    assert rc == 1
    err = capsys.readouterr().err
    assert "trial 02_01 does not parse, deleted" in err and "02_01.amc" in err
    assert not (out / "02/02_01.amc").exists()
    assert (out / "02/02_02.amc").is_file()
    # --no-verify keeps whatever the server sent.
    rc = cli("--trials", "02_01", "--out", out, "--base-url", mirror.url, "--quiet", "--no-verify")
    assert rc == 0
    assert (out / "02/02_01.amc").read_bytes() == garbage


def test_subjects_fetch_only_the_skeleton(mirror: Mirror, tmp_path: Path) -> None:
    out = tmp_path / "cmu"
    assert cli("--subjects", "01", "--out", out, "--base-url", mirror.url, "--quiet") == 0
    assert mirror.requests == ["/subjects/01/01.asf"]
    assert [p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()] == ["01/01.asf"]


def test_trial_lists_cover_the_paper_categories() -> None:
    lists = download.trial_lists()
    assert set(lists) >= {"paper", "small"}
    paper = lists["paper"]
    assert list(paper) == ["walking", "jumping", "punching", "golf"]
    for cat, ids in paper.items():
        assert ids and len(set(ids)) == len(ids), cat
        assert all(cmu.TRIAL_RE.match(t) for t in ids), cat
    assert {"02_01", "02_02", "07_01"} <= set(paper["walking"])
    assert {"13_32", "13_39", "13_40", "13_41", "16_01"} <= set(paper["jumping"])
    assert {
        "02_05",
        "13_17",
        "13_18",
        "14_01",
        "14_02",
        "14_03",
        "15_13",
        "17_10",
        "143_23",
        "144_13",
        "144_14",
        "144_20",
        "144_21",
    } == set(paper["punching"])
    assert all(t.startswith("64_") for t in paper["golf"])
    small = lists["small"]
    assert list(small) == list(paper) and all(len(v) == 1 for v in small.values())
    for cat, ids in small.items():
        assert set(ids) <= set(paper[cat]), cat
    assert len(download.trial_list("paper")) == sum(len(v) for v in paper.values())


def test_interrupted_download_leaves_no_file(mirror: Mirror, tmp_path: Path) -> None:
    job = download.plan(["02_01"], [], mirror.url, tmp_path)[1]
    assert job.trial == "02_01"

    def interrupt(n: int) -> None:
        raise KeyboardInterrupt  # Ctrl-C in the middle of the body

    with pytest.raises(KeyboardInterrupt):
        download.fetch(job, on_bytes=interrupt)
    assert not job.dest.exists()
    assert leftovers(tmp_path) == []


def test_unquoted_ids_in_the_yaml_are_caught(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Bare 13_32 is the YAML 1.1 integer 1332: the loader must refuse it, not fetch 1332.
    (tmp_path / download.TRIAL_LISTS_RESOURCE).write_text("paper:\n  jumping: [13_32]\n")
    monkeypatch.setattr(cmu.importlib.resources, "files", lambda package: tmp_path)
    with pytest.raises(ValueError, match="1332 is not a trial id"):
        download.trial_lists()


def test_ctrl_c_exits_cleanly(
    mirror: Mirror,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    real_fetch = download.fetch

    def fetch_then_interrupt(job: download.FileJob, **kw: object) -> int:
        if job.trial == "02_02":
            raise KeyboardInterrupt
        return real_fetch(job, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(download, "fetch", fetch_then_interrupt)
    out = tmp_path / "cmu"
    rc = cli("--trials", "02_01,02_02", "--out", out, "--base-url", mirror.url, "--quiet")
    assert rc == download.EXIT_INTERRUPTED
    err = capsys.readouterr().err
    assert "interrupted after 2 fetched" in err and "Traceback" not in err
    assert (out / "02/02_01.amc").is_file() and not (out / "02/02_02.amc").exists()


def test_progress_bars_on_a_terminal(
    mirror: Mirror,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(download, "_use_bars", lambda quiet: not quiet)  # pretend a TTY
    mirror.overrides["/subjects/03/03_01.amc"] = lambda h, body: serve(h, body, length=False)
    out = tmp_path / "cmu"
    rc = cli("--trials", "02_01,02_04,03_01", "--out", out, "--base-url", mirror.url)
    assert rc == 1
    captured = capsys.readouterr()
    assert "file" in captured.err and "100%" in captured.err  # the tqdm bars
    assert f"fetched {out / '02' / '02_01.amc'}" in captured.out
    assert "verified trial 03_01: 432 frames" in captured.out
    assert "trial 02_04 not found" in captured.err
    assert (out / "03/03_01.amc").read_bytes() == mirror.body("03/03_01.amc")
