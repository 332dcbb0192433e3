"""CMU Graphics Lab mocap files: trial ids and named lists, the files a request needs, and
fetching them (pooch's HTTP downloader, our retry policy), then checking they parse.

The CMU site serves one folder per subject: trial 02_01 is `{base}02/02_01.amc` and the
subject's skeleton `{base}02/02.asf`. Files land in `OUT/<subject>/` under the same names, the
layout `motionprior.data.io.load_motion` expects (the ASF beside the AMC).

Guarantees: a file under its final name is always complete (pooch streams into a temporary
file in the same folder, renamed into place when the body is whole), so a present file is
skipped without asking the server; connection errors, timeouts and HTTP 5xx are retried with
exponential backoff (`retry_delay`, doubling), a 404 is final. CMU publishes no checksums: a
fetched file is checked by parsing it (`verify`).
"""

from __future__ import annotations

import importlib.resources
import os
import re
import socket
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import pooch
import requests

from motionprior.data.files import atomic_path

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

_CHUNK = 64 * 1024
_TIMED_OUT = "timed out"
_USER_AGENT = "motionprior-data/0.1 (pooch)"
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
    return _checked_ids(
        items,
        TRIAL_RE,
        lambda bad: (
            f"bad trial id{'s' if len(bad) > 1 else ''} {bad_list(bad)}: "
            "expected <subject>_<trial> with a 2- or 3-digit subject and a 2-digit trial, "
            "zero-padded as on the CMU site (e.g. 02_01, 143_23)"
        ),
    )


def parse_subject_ids(items: Iterable[str]) -> list[str]:
    """Split comma-separated subject ids (`02`, `143`), check them, deduplicate in order."""
    return _checked_ids(
        items,
        SUBJECT_RE,
        lambda bad: (
            f"bad subject id {bad_list(bad)}: expected 2 or 3 digits, "
            "zero-padded as on the CMU site (e.g. 02, 143)"
        ),
    )


def bad_list(bad: list[str]) -> str:
    return ", ".join(repr(b) for b in bad)


def _checked_ids(
    items: Iterable[str], pattern: re.Pattern, message: Callable[[list[str]], str]
) -> list[str]:
    """The ids of `items` (comma-separated, deduplicated) or UsageError(message(bad ones))."""
    ids, bad = _split_ids(items, pattern)
    if bad:
        raise UsageError(message(bad))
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
    if isinstance(err, requests.Timeout):
        return _TIMED_OUT
    # requests wraps urllib3's errors, which wrap the socket's: the innermost OSError says it
    seen, e = set(), err
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, OSError) and e.strerror:
            return e.strerror
        if isinstance(e, socket.gaierror):
            return f"cannot resolve host ({e})"
        inner = getattr(e, "reason", None) or (e.args[0] if e.args else None)
        e = inner if isinstance(inner, BaseException) else e.__context__
    return str(err) or type(err).__name__


class _LazyFile:
    """The file pooch writes the body to, created at the first byte: a server that never
    answers leaves no file and no folder behind."""

    def __init__(self, path: Path):
        self.path, self._f = path, None

    def write(self, data: bytes) -> None:
        if self._f is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(self.path, "wb")  # noqa: SIM115  (closed in close())
        self._f.write(data)

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()


class _Progress:
    """The progress-bar object pooch's HTTPDownloader drives, reporting to our callbacks."""

    def __init__(self, on_start: Callable[[int | None], None], on_bytes: Callable[[int], None]):
        self.on_start, self.on_bytes = on_start, on_bytes
        self._total: int | None = None

    @property
    def total(self) -> int | None:
        return self._total

    @total.setter
    def total(self, n: int) -> None:  # set once the response's headers are in (0: unknown)
        self._total = n or None
        self.on_start(self._total)

    def update(self, n: int) -> None:
        self.on_bytes(n)

    def reset(self) -> None:
        pass

    def close(self) -> None:
        pass


def _fetch_once(
    job: FileJob,
    timeout: float,
    on_start: Callable[[int | None], None],
    on_bytes: Callable[[int], None],
) -> int:
    """One try: pooch's HTTPDownloader streams `job.url` into a temporary file beside
    `job.dest`, renamed onto it when complete (urllib3 checks the Content-Length).

    Raises NotFoundError, _TransientError (worth retrying) or DownloadError; OSError from the
    local disk propagates. Returns the number of bytes written.
    """
    progress = _Progress(on_start, on_bytes)
    get = pooch.HTTPDownloader(
        progressbar=progress,
        chunk_size=_CHUNK,
        timeout=timeout,
        headers={"User-Agent": _USER_AGENT},
    )
    with atomic_path(job.dest, ".part") as tmp:
        body = _LazyFile(tmp)
        try:
            get(job.url, body, None)
        except requests.HTTPError as e:
            code, reason = e.response.status_code, e.response.reason
            if code in (404, 410):
                raise NotFoundError(f"{job.label} not found at {job.url}") from None
            msg = f"HTTP {code} {reason}"
            if code >= 500 or code in _RETRY_STATUS:
                raise _TransientError(msg, connected=True) from None
            raise DownloadError(f"{job.label}: {msg} from {job.url}") from None
        except requests.exceptions.ChunkedEncodingError:  # the body ended early
            got = tmp.stat().st_size if tmp.exists() else 0
            of = f" of {progress.total}" if progress.total else ""
            raise _TransientError(f"connection closed after {got}{of} bytes", True) from None
        except requests.RequestException as e:
            # no response (DNS, refused, connect timeout) unless a read timed out
            connected = isinstance(e, requests.ReadTimeout)
            raise _TransientError(_describe(e), connected=connected) from None
        finally:
            body.close()
        got = tmp.stat().st_size if tmp.exists() else 0
        if got == 0:
            raise DownloadError(f"{job.label}: empty response from {job.url}")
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
    # imported here for speed: numpy/scipy only once files were fetched (not for --help)
    from motionprior.data.io import MotionFormatError, load_motion, read_asf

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
