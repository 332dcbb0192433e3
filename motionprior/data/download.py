"""`motionprior-data download cmu`: fetch CMU Graphics Lab ASF/AMC files over HTTP.

The command line over motionprior.data.cmu (trial ids and lists, what to fetch, fetching with
pooch's downloader and retries, verification): options, progress bars and the one-line
reports. Exit status of `run`: 0 all files present and valid, 1 some files failed (summary
printed), 2 bad arguments (trial ids, list names), 3 server unreachable, 130 interrupted
(Ctrl-C). An unreachable server gives one line of explanation, never a traceback.

Use `add_arguments`/`run` to mount the command in a larger CLI, or `main` standalone
(`python -m motionprior.data.download cmu --list small --out data/cmu`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from motionprior.data.cmu import (
    AMC_URL_LAYOUT,
    ASF_URL_LAYOUT,
    BASE_URL_ENV,
    DEFAULT_BASE_URL,
    TRIAL_LISTS_RESOURCE,
    DownloadError,
    FileJob,
    NotFoundError,
    UnreachableError,
    UsageError,
    fetch,
    is_present,
    parse_subject_ids,
    parse_trial_ids,
    plan,
    resolve_base_url,
    trial_list,
    trial_lists,
    verify,
)

__all__ = [
    "DownloadError",
    "FileJob",
    "NotFoundError",
    "TRIAL_LISTS_RESOURCE",
    "UnreachableError",
    "UsageError",
    "fetch",
    "plan",
    "trial_list",
    "trial_lists",
    "add_arguments",
    "run",
    "main",
]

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
