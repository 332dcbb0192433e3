"""`motionprior-data download cmu`: fetch CMU Graphics Lab ASF/AMC files over HTTP.

The CMU site serves one folder per subject: trial 02_01 is `{base}02/02_01.amc` and the
subject's skeleton `{base}02/02.asf`. Files land in `OUT/<subject>/` under the same names, the
layout `motionprior.data.io.load_motion` expects (the ASF beside the AMC).

Guarantees: a file under its final name is always complete (downloads go to a temporary file in
the same folder and are `os.replace`d into place, after a Content-Length check), so a file that
is present is skipped without asking the server; connection errors, timeouts and HTTP 5xx are
retried with exponential backoff, a 404 is reported and the other files still come; an
unreachable server gives one line of explanation, never a traceback.

Exit status of `run`: 0 all files present and valid, 1 some files failed (summary printed),
2 bad arguments (trial ids, list names), 3 server unreachable, 130 interrupted (Ctrl-C).

Use `add_arguments`/`run` to mount the command in a larger CLI, or `main` standalone
(`python -m motionprior.data.download cmu --list small --out data/cmu`).
"""

from __future__ import annotations

import argparse
import http.client
import importlib.resources
import os
import re
import socket
import sys
import tempfile
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

DEFAULT_BASE_URL = "http://mocap.cs.cmu.edu/subjects/"
BASE_URL_ENV = "MOTIONPRIOR_CMU_URL"
# Paths below the base URL; change these if a mirror uses another layout.
ASF_URL_LAYOUT = "{subject}/{subject}.asf"
AMC_URL_LAYOUT = "{subject}/{trial}.amc"
# Local layout: fixed, because load_motion looks for `<subject>.asf` beside `<subject>_<nn>.amc`.
ASF_LOCAL_LAYOUT = "{subject}/{subject}.asf"
AMC_LOCAL_LAYOUT = "{subject}/{trial}.amc"

TRIAL_LISTS_RESOURCE = "cmu_trials.yaml"
TRIAL_RE = re.compile(r"^\d{2,3}_\d{2}$")
SUBJECT_RE = re.compile(r"^\d{2,3}$")

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_UNREACHABLE = 0, 1, 2, 3
EXIT_INTERRUPTED = 130  # the shell's code for Ctrl-C

# For a CLI that mounts add_arguments on its own (sub)parser.
HELP = "fetch CMU mocap trials (ASF + AMC) over HTTP"
DESCRIPTION = (
    "Fetch CMU Graphics Lab mocap trials (ASF skeleton + AMC motion) into DIR/<subject>/, "
    "skipping files already present."
)
EPILOG = (
    "exit status: 0 ok, 1 some files failed, 2 bad arguments, 3 server unreachable. "
    "example: motionprior-data download cmu --list small --out data/cmu"
)

_CHUNK = 64 * 1024
_TIMED_OUT = "timed out"
_USER_AGENT = "motionprior-data/0.1 (python urllib)"
# Worth retrying: the server is overloaded or briefly broken, not "this file does not exist".
_RETRY_STATUS = frozenset({408, 425, 429})


class UsageError(ValueError):
    """Bad command-line input (trial id, subject id, list name): exit status 2."""


class DownloadError(Exception):
    """A file could not be fetched; the message says why (no traceback is shown to users)."""


class NotFoundError(DownloadError):
    """The server answered 404/410: the file does not exist there. Never retried."""


class UnreachableError(DownloadError):
    """No connection could be made on any try (DNS failure, refused, connect timeout)."""


class _TransientError(DownloadError):
    """One try failed in a way worth retrying. `connected`: the server was reached."""

    def __init__(self, message: str, connected: bool):
        super().__init__(message)
        self.connected = connected


# ---------------------------------------------------------------------------------------------
# Trial ids and named lists


def _split_ids(items: Iterable[str], pattern: re.Pattern) -> tuple[list[str], list[str]]:
    """Comma-separated ids, deduplicated in order: (those matching pattern, the others)."""
    out: dict[str, None] = {}
    bad = []
    for item in items:
        for tok in item.split(","):
            tok = tok.strip()
            if not tok:
                continue  # tolerate "02_01,,13_32," from shell loops
            if pattern.match(tok):
                out[tok] = None
            else:
                bad.append(tok)
    return list(out), bad


def parse_trial_ids(items: Iterable[str]) -> list[str]:
    """Split comma-separated trial ids, check each is `SS_TT`/`SSS_TT`, deduplicate in order."""
    ids, bad = _split_ids(items, TRIAL_RE)
    if bad:
        raise UsageError(
            f"bad trial id{'s' if len(bad) > 1 else ''} {', '.join(repr(b) for b in bad)}: "
            "expected <subject>_<trial> with a 2- or 3-digit subject and a 2-digit trial, "
            "zero-padded as on the CMU site (e.g. 02_01, 143_23)"
        )
    return ids


def parse_subject_ids(items: Iterable[str]) -> list[str]:
    """Split comma-separated subject ids (`02`, `143`), check them, deduplicate in order."""
    ids, bad = _split_ids(items, SUBJECT_RE)
    if bad:
        raise UsageError(
            f"bad subject id {', '.join(repr(b) for b in bad)}: expected 2 or 3 digits, "
            "zero-padded as on the CMU site (e.g. 02, 143)"
        )
    return ids


def trial_lists() -> dict[str, dict[str, list[str]]]:
    """The named trial lists of `motionprior/data/cmu_trials.yaml`: name -> category -> ids.

    A list written as a plain sequence is returned as the single category `all`.
    Raises ValueError if an entry is not a quoted trial id (YAML reads bare 13_32 as 1332).
    """
    import yaml  # deferred: only the --list path needs it

    text = (
        importlib.resources.files("motionprior.data")
        .joinpath(TRIAL_LISTS_RESOURCE)
        .read_text(encoding="utf-8")
    )
    raw = yaml.safe_load(text) or {}
    if not isinstance(raw, dict):
        raise ValueError(f"{TRIAL_LISTS_RESOURCE}: expected a mapping of list names")
    lists: dict[str, dict[str, list[str]]] = {}
    for name, value in raw.items():
        cats = value if isinstance(value, dict) else {"all": value}
        lists[str(name)] = {}
        for cat, ids in cats.items():
            if not isinstance(ids, list):
                raise ValueError(f"{TRIAL_LISTS_RESOURCE}: {name}.{cat} is not a list")
            for t in ids:
                if not (isinstance(t, str) and TRIAL_RE.match(t)):
                    raise ValueError(
                        f"{TRIAL_LISTS_RESOURCE}: {name}.{cat} entry {t!r} is not a trial id "
                        '(quote ids in the YAML: "02_01")'
                    )
            lists[str(name)][str(cat)] = list(ids)
    return lists


def trial_list(name: str) -> list[str]:
    """All trial ids of the named list (categories concatenated, duplicates removed)."""
    lists = trial_lists()
    if name not in lists:
        raise UsageError(f"unknown trial list {name!r}; available: {', '.join(sorted(lists))}")
    return list(dict.fromkeys(t for ids in lists[name].values() for t in ids))


# ---------------------------------------------------------------------------------------------
# Planning


@dataclass(frozen=True)
class FileJob:
    """One file to fetch: an ASF skeleton (trial None) or an AMC trial."""

    subject: str
    trial: str | None
    url: str
    dest: Path

    @property
    def kind(self) -> str:
        return "asf" if self.trial is None else "amc"

    @property
    def label(self) -> str:
        return f"skeleton {self.subject}" if self.trial is None else f"trial {self.trial}"


def resolve_base_url(base_url: str | None) -> str:
    """--base-url, else $MOTIONPRIOR_CMU_URL, else the CMU site; always ending in '/'."""
    url = base_url or os.environ.get(BASE_URL_ENV) or DEFAULT_BASE_URL
    return url if url.endswith("/") else url + "/"


def plan(
    trials: Sequence[str], subjects: Sequence[str], base_url: str, out: str | os.PathLike
) -> list[FileJob]:
    """The files to fetch, grouped by subject: its ASF first, then its AMCs.

    Every subject of `trials` gets its ASF (the AMC is unreadable without it); `subjects` adds
    the ASF of further subjects on its own.
    """
    base = resolve_base_url(base_url)
    out = Path(out)
    by_subject: dict[str, list[str]] = {}
    for t in trials:
        by_subject.setdefault(t.split("_")[0], []).append(t)
    for s in subjects:
        by_subject.setdefault(s, [])
    jobs = []
    for subject, ts in by_subject.items():
        jobs.append(
            FileJob(
                subject,
                None,
                base + ASF_URL_LAYOUT.format(subject=subject),
                out / ASF_LOCAL_LAYOUT.format(subject=subject),
            )
        )
        for t in ts:
            jobs.append(
                FileJob(
                    subject,
                    t,
                    base + AMC_URL_LAYOUT.format(subject=subject, trial=t),
                    out / AMC_LOCAL_LAYOUT.format(subject=subject, trial=t),
                )
            )
    return jobs


def is_present(path: Path) -> bool:
    """A file under its final name is complete (we only ever os.replace finished downloads)."""
    try:
        return path.is_file() and path.stat().st_size > 0
    except OSError:
        return False


# ---------------------------------------------------------------------------------------------
# Fetching


def _describe(err: BaseException) -> str:
    """A short human reason for a network error ('Connection refused', 'timed out')."""
    if isinstance(err, urllib.error.URLError) and not isinstance(err, urllib.error.HTTPError):
        reason = err.reason
        if isinstance(reason, BaseException):
            return _describe(reason)
        return str(reason)
    if isinstance(err, socket.gaierror):
        return f"cannot resolve host ({err.strerror or err})"
    if isinstance(err, TimeoutError):
        return _TIMED_OUT
    if isinstance(err, http.client.IncompleteRead):
        return f"connection closed after {len(err.partial)} bytes"
    if isinstance(err, OSError) and err.strerror:
        return err.strerror
    return str(err) or type(err).__name__


def _fetch_once(
    job: FileJob,
    timeout: float,
    on_start: Callable[[int | None], None],
    on_bytes: Callable[[int], None],
) -> int:
    """One try: stream `job.url` into a temporary file beside `job.dest`, then rename it.

    Raises NotFoundError, _TransientError (worth retrying) or DownloadError; OSError from the
    local disk propagates. Returns the number of bytes written.
    """
    req = urllib.request.Request(job.url, headers={"User-Agent": _USER_AGENT})
    try:
        resp = urllib.request.urlopen(req, timeout=timeout)
    except urllib.error.HTTPError as e:
        e.close()
        if e.code in (404, 410):
            raise NotFoundError(f"{job.label} not found at {job.url}") from None
        msg = f"HTTP {e.code} {e.reason}"
        if e.code >= 500 or e.code in _RETRY_STATUS:
            raise _TransientError(msg, connected=True) from None
        raise DownloadError(f"{job.label}: {msg} from {job.url}") from None
    except urllib.error.URLError as e:
        # urlopen wraps errors of the connect/send phase only: DNS, refused, connect timeout.
        if isinstance(e.reason, FileNotFoundError):  # file:// mirror without this file
            raise NotFoundError(f"{job.label} not found at {job.url}") from None
        raise _TransientError(_describe(e), connected=False) from None
    except (OSError, http.client.HTTPException) as e:
        # Connected, but no valid response (server closed, read timeout on the status line).
        raise _TransientError(_describe(e), connected=True) from None

    with resp:
        header = resp.headers.get("Content-Length")
        try:
            length: int | None = int(header) if header is not None else None
        except ValueError:
            length = None
        job.dest.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(
            dir=job.dest.parent, prefix=f".{job.dest.name}.", suffix=".part"
        )
        try:
            got = 0
            on_start(length)
            with os.fdopen(fd, "wb") as f:
                while True:
                    try:
                        chunk = resp.read(_CHUNK)
                    except (OSError, http.client.HTTPException) as e:
                        raise _TransientError(_describe(e), connected=True) from None
                    if not chunk:
                        break
                    f.write(chunk)
                    got += len(chunk)
                    on_bytes(len(chunk))
                f.flush()
                os.fsync(f.fileno())
            # http.client returns b"" at a premature EOF instead of raising: check ourselves.
            if length is not None and got != length:
                raise _TransientError(
                    f"connection closed after {got} of {length} bytes", connected=True
                )
            if got == 0:
                raise DownloadError(f"{job.label}: empty response from {job.url}")
            os.replace(tmp_name, job.dest)
        except BaseException:
            # Also on KeyboardInterrupt: never leave a .part file behind.
            try:
                os.unlink(tmp_name)
            except OSError:
                pass
            raise
    return got


def fetch(
    job: FileJob,
    *,
    timeout: float = 30.0,
    retries: int = 3,
    retry_delay: float = 1.0,
    on_retry: Callable[[str, bool, bool], None] | None = None,
    on_start: Callable[[int | None], None] = lambda n: None,
    on_bytes: Callable[[int], None] = lambda n: None,
    sleep: Callable[[float], None] = time.sleep,
) -> int:
    """Fetch one file, retrying transient failures `retries` times (delay doubling each time).

    `on_retry(message, connected, timed_out)` hears of each retry (`connected`: the server
    answered; `timed_out`: the try hit the socket timeout).
    Raises NotFoundError (never retried), UnreachableError (no try connected), DownloadError.
    Returns the number of bytes written to `job.dest`.
    """
    connected = False
    last: _TransientError | None = None
    for attempt in range(retries + 1):
        try:
            return _fetch_once(job, timeout, on_start, on_bytes)
        except _TransientError as e:
            last, connected = e, connected or e.connected
            if attempt < retries:
                delay = retry_delay * 2**attempt
                if on_retry is not None:
                    on_retry(
                        f"{job.label}: {e}; retry {attempt + 1}/{retries} in {delay:.3g} s",
                        e.connected,
                        str(e) == _TIMED_OUT,
                    )
                sleep(delay)
        except OSError as e:  # the local disk, not the network
            raise DownloadError(f"{job.label}: cannot write {job.dest}: {_describe(e)}") from None
    assert last is not None
    tries = f"{retries + 1} tr{'ies' if retries else 'y'}"
    if not connected:
        raise UnreachableError(str(last))
    raise DownloadError(f"{job.label}: {last} (gave up after {tries}, {job.url})")


# ---------------------------------------------------------------------------------------------
# Verification


def verify(jobs: Sequence[FileJob], fetched: set[Path], say: Callable[[str], None]) -> list[str]:
    """Parse what this run fetched; delete and report files that do not parse.

    An AMC is checked when it or its subject's ASF was fetched now (files that were already
    present were checked by the run that fetched them). Returns failure messages.
    """
    from motionprior.data.io import MotionFormatError, load_motion, read_asf  # heavy: numpy/scipy

    failures = []
    asfs = {j.subject: j for j in jobs if j.trial is None}
    for subject, asf in asfs.items():
        amcs = [j for j in jobs if j.subject == subject and j.trial is not None]
        new_asf = asf.dest in fetched
        todo = [j for j in amcs if (new_asf or j.dest in fetched) and is_present(j.dest)]
        if not new_asf and not todo:
            continue
        if not is_present(asf.dest):
            failures.append(
                f"trials {', '.join(j.trial or '' for j in todo)} not verified: "
                f"skeleton {asf.dest} is missing"
            )
            continue
        try:
            read_asf(asf.dest)
        except MotionFormatError as e:
            asf.dest.unlink(missing_ok=True)
            failures.append(f"skeleton {subject} does not parse, deleted: {e}")
            continue
        for j in todo:
            try:
                motion = load_motion(j.dest)
            except MotionFormatError as e:
                j.dest.unlink(missing_ok=True)
                failures.append(f"{j.label} does not parse, deleted: {e}")
            else:
                say(f"verified {j.label}: {motion.num_frames} frames")
    return failures


# ---------------------------------------------------------------------------------------------
# Command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the `download` options (positional `source`, --trials, --list, --out, ...)."""
    parser.add_argument("source", choices=["cmu"], help="data source (CMU Graphics Lab mocap)")
    parser.add_argument(
        "--trials",
        action="append",
        default=[],
        metavar="IDS",
        help="comma-separated trial ids, e.g. 02_01,13_32 (repeatable)",
    )
    parser.add_argument(
        "--list",
        dest="lists",
        action="append",
        default=[],
        metavar="NAME",
        help="a named trial list from motionprior/data/cmu_trials.yaml "
        "(paper, small; repeatable; combined with --trials)",
    )
    parser.add_argument(
        "--subjects",
        action="append",
        default=[],
        metavar="IDS",
        help="comma-separated subject ids, e.g. 02,13: also fetch these subjects' ASF skeletons",
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="destination: DIR/<subject>/")
    parser.add_argument(
        "--base-url",
        default=None,
        metavar="URL",
        help=f"server root of the per-subject layout (default: ${BASE_URL_ENV} or "
        f"{DEFAULT_BASE_URL}; files are URL{AMC_URL_LAYOUT} and URL{ASF_URL_LAYOUT})",
    )
    parser.add_argument(
        "--retries",
        type=int,
        default=3,
        metavar="N",
        help="retries per file on errors/5xx (default: 3)",
    )
    parser.add_argument(
        "--retry-delay",
        type=float,
        default=1.0,
        metavar="S",
        help="first retry delay in seconds, doubled each retry (default: 1)",
    )
    parser.add_argument(
        "--timeout", type=float, default=30.0, metavar="S", help="socket timeout (default: 30)"
    )
    parser.add_argument(
        "--no-verify",
        dest="verify",
        action="store_false",
        help="do not parse the fetched AMC/ASF files (default: parse, delete bad ones)",
    )
    parser.add_argument(
        "--dry-run", action="store_true", help="print what would be fetched, fetch nothing"
    )
    parser.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bar (shown on a terminal) or per-file lines; errors only",
    )


class _Reporter:
    """Prints info to stdout and errors to stderr without tearing the progress bars."""

    def __init__(self, quiet: bool, out: TextIO | None = None, err: TextIO | None = None):
        self.quiet = quiet
        self.out = out if out is not None else sys.stdout
        self.err = err if err is not None else sys.stderr
        self.bars_active = False

    def _write(self, msg: str, file: TextIO) -> None:
        if self.bars_active:
            from tqdm import tqdm

            tqdm.write(msg, file=file)
        else:
            print(msg, file=file, flush=True)

    def info(self, msg: str) -> None:
        if not self.quiet:
            self._write(msg, self.out)

    def note(self, msg: str) -> None:
        """Progress news that is not a failure (a retry): stderr, silenced by --quiet."""
        if not self.quiet:
            self._write(msg, self.err)

    def error(self, msg: str) -> None:
        self._write(msg, self.err)


def run(args: argparse.Namespace) -> int:
    """Execute `download cmu` for parsed `args`; returns the exit status (see module doc)."""
    rep = _Reporter(args.quiet)
    try:
        trials = parse_trial_ids(args.trials)
        for name in args.lists:
            for n in name.split(","):
                if n.strip():
                    trials.extend(trial_list(n.strip()))
        trials = list(dict.fromkeys(trials))
        subjects = parse_subject_ids(args.subjects)
        if args.retries < 0 or args.retry_delay < 0 or args.timeout <= 0:
            raise UsageError("--retries and --retry-delay must be >= 0, --timeout > 0")
    except (UsageError, ValueError) as e:
        rep.error(f"error: {e}")
        return EXIT_USAGE
    if not trials and not subjects:
        rep.error("error: nothing to download: give --trials, --list or --subjects")
        return EXIT_USAGE

    base = resolve_base_url(args.base_url)
    jobs = plan(trials, subjects, base, args.out)

    if args.dry_run:
        todo = [j for j in jobs if not is_present(j.dest)]
        todo_dests = {j.dest for j in todo}
        for j in jobs:
            if j.dest in todo_dests:
                print(f"fetch {j.url} -> {j.dest}")
            else:
                print(f"skip  {j.dest} (present)")
        print(
            f"dry run: {len(todo)} file(s) to fetch, {len(jobs) - len(todo)} present "
            f"({len(trials)} trial(s), {len({j.subject for j in jobs})} subject(s)) from {base}"
        )
        return EXIT_OK

    fetched: set[Path] = set()
    failures: list[str] = []
    skipped = 0
    nbytes = 0
    unreachable: str | None = None
    reached = False  # has the server answered yet?
    interrupted = False

    def on_retry(msg: str, connected: bool, timed_out: bool) -> None:
        # Until the server first answers, a failed connect is reported once, as "cannot reach";
        # a slow connect timeout is still worth a word while the user waits.
        if reached or connected or timed_out:
            rep.note(msg)

    bars = _Bars(enabled=_use_bars(args.quiet), total=len(jobs))
    rep.bars_active = bars.enabled
    try:
        for job in jobs:
            bars.set_description(job)
            if is_present(job.dest):
                skipped += 1
                rep.info(f"skip {job.dest} (already present)")
                bars.file_done()
                continue
            try:
                nbytes += fetch(
                    job,
                    timeout=args.timeout,
                    retries=args.retries,
                    retry_delay=args.retry_delay,
                    on_retry=on_retry,
                    on_start=bars.start_bytes,
                    on_bytes=bars.add_bytes,
                )
            except UnreachableError as e:
                # The connection failed on every try: the other files would fare no better.
                unreachable = str(e)
                bars.discard()
                break
            except DownloadError as e:  # includes NotFoundError: report, go on with the rest
                reached = True
                failures.append(str(e))
                rep.error(f"error: {e}")
            else:
                reached = True
                fetched.add(job.dest)
                rep.info(f"fetched {job.dest}")
            finally:
                bars.end_bytes()
            bars.file_done()
    except KeyboardInterrupt:
        interrupted = True
        bars.discard()
    finally:
        bars.close()
        rep.bars_active = False

    if interrupted:
        # fetch() has removed its temporary file: what is on disk is complete, so say so.
        rep.error(
            f"interrupted after {len(fetched)} fetched, {skipped} present of {len(jobs)} files; "
            "files on disk are complete: run again to fetch the rest"
        )
        return EXIT_INTERRUPTED

    if unreachable is not None:
        if fetched or skipped or failures:
            rep.error(
                f"stopped after {len(fetched)} fetched, {skipped} present, "
                f"{len(failures)} failed of {len(jobs)} files"
            )
        rep.error(
            f"cannot reach {base}: {unreachable} "
            f"(offline? set --base-url or {BASE_URL_ENV} to a mirror)"
        )
        return EXIT_UNREACHABLE

    if args.verify and fetched:
        bad = verify(jobs, fetched, rep.info)
        for msg in bad:
            rep.error(f"error: {msg}")
        failures.extend(bad)

    summary = (
        f"{len(fetched)} fetched ({_human(nbytes)}), {skipped} already present, "
        f"{len(failures)} failed, of {len(jobs)} files in {args.out}"
    )
    if failures:
        rep.error(f"download incomplete: {summary}")
        for msg in failures:
            rep.error(f"  - {msg}")
        return EXIT_FAILED
    rep.info(f"done: {summary}")
    return EXIT_OK


def _use_bars(quiet: bool) -> bool:
    """Progress bars only on a terminal: in logs and CI their redraws are noise."""
    if quiet:
        return False
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed stderr
        return False


def _human(n: int) -> str:
    """Bytes as '812 B', '267.0 KiB', '3.5 MiB'."""
    if n < 1024:
        return f"{n} B"
    if n < 1024**2:
        return f"{n / 1024:.1f} KiB"
    return f"{n / 1024**2:.1f} MiB"


class _Bars:
    """A tqdm bar over files, plus a transient bytes bar while a sized file streams."""

    def __init__(self, enabled: bool, total: int):
        self.enabled = enabled
        self.files: Any = None
        self.bytes: Any = None
        if enabled:
            from tqdm import tqdm

            self._tqdm = tqdm
            self.files = tqdm(total=total, unit="file", desc="cmu", dynamic_ncols=True)

    def set_description(self, job: FileJob) -> None:
        if self.files is not None:
            self.files.set_postfix_str(job.dest.name, refresh=False)

    def start_bytes(self, length: int | None) -> None:
        self.end_bytes()  # a retry restarts the file
        if self.enabled and length:
            self.bytes = self._tqdm(
                total=length,
                unit="B",
                unit_scale=True,
                unit_divisor=1024,
                leave=False,
                position=1,
                dynamic_ncols=True,
            )

    def add_bytes(self, n: int) -> None:
        if self.bytes is not None:
            self.bytes.update(n)

    def end_bytes(self) -> None:
        if self.bytes is not None:
            self.bytes.close()
            self.bytes = None

    def file_done(self) -> None:
        if self.files is not None:
            self.files.update(1)

    def discard(self) -> None:
        """Close without leaving the bar on screen (the run ends with one error line)."""
        if self.files is not None:
            self.files.leave = False

    def close(self) -> None:
        self.end_bytes()
        if self.files is not None:
            self.files.close()


def build_parser() -> argparse.ArgumentParser:
    """The standalone parser of `main` (the motionprior-data CLI mounts add_arguments itself)."""
    parser = argparse.ArgumentParser(
        prog="motionprior-data download", description=DESCRIPTION, epilog=EPILOG
    )
    add_arguments(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse `argv` (default sys.argv[1:]) and run; returns the exit status."""
    return run(build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
