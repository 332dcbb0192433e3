"""`python -m bench [name ...]`: run every bench/bench_*.py (or the named ones)."""

from __future__ import annotations

import importlib
import pkgutil
import sys

import torch

import bench
from bench.common import machine


def main(argv: list[str]) -> None:
    names = sorted(
        m.name for m in pkgutil.iter_modules(bench.__path__) if m.name.startswith("bench_")
    )
    wanted = [n if n.startswith("bench_") else f"bench_{n}" for n in argv] or names
    print(f"machine: {machine()}")
    threads = torch.get_num_threads()
    for name in wanted:
        print(f"\n== {name} ==", flush=True)
        torch.set_num_threads(threads)  # a bench that pins one thread must not pin the next
        importlib.import_module(f"bench.{name}").main()


if __name__ == "__main__":
    main(sys.argv[1:])
