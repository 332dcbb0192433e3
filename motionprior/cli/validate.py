"""Running a command-line entry point: one-line failures and no litter.

`guard` turns a ConfigError (or another listed error) into `<prog>: error: ...` on stderr and
a non-zero exit, and removes the run directory Hydra made for the failed run when nothing but
Hydra's own files is in it. The config checks themselves live in motionprior.config
(re-exported here for the entry points).
"""

from __future__ import annotations

import os
import shutil
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from motionprior.config import (
    check_eval_config,
    check_fit_config,
    check_reconstruct_config,
    checked,
)
from motionprior.errors import ConfigError, existing_file

__all__ = [
    "ConfigError",
    "check_eval_config",
    "check_fit_config",
    "check_reconstruct_config",
    "checked",
    "existing_file",
    "guard",
    "hydra_run_dir",
    "remove_run_dir",
]

# conf/hydra/launcher/{joblib,submitit_local,submitit_slurm}.yaml are complete launcher configs
# under the plugins' own names, with our defaults: Hydra checks them against the plugins'
# schemas (what we want) and warns that this matching by name is deprecated
warnings.filterwarnings("ignore", message=r"(?s).*is validated against ConfigStore schema")

# what Hydra puts in a run directory itself (its configs, the job log)
_HYDRA_FILES = {".hydra"}


# -- running a CLI -------------------------------------------------------------------------


def _only_hydra_files(folder: Path) -> bool:
    """True when `folder` holds nothing but what Hydra writes itself (no result of ours)."""
    return folder.is_dir() and all(
        p.name in _HYDRA_FILES or (p.suffix == ".log" and p.stat().st_size == 0)
        for p in folder.iterdir()
    )


def remove_run_dir(run_dir: Path, runs_root: Path | None = None) -> None:
    """Remove a failed run's directory, then its parents left empty (`runs_root` included)."""
    shutil.rmtree(run_dir, ignore_errors=True)
    if runs_root is None:
        return
    root = runs_root.resolve()
    parent = run_dir.resolve().parent
    while (parent == root or root in parent.parents) and not any(parent.iterdir()):
        parent.rmdir()
        parent = parent.parent


@contextmanager
def guard(
    prog: str,
    run_dir: str | os.PathLike | None,
    errors: tuple[type[BaseException], ...] = (ConfigError,),
    runs_root: str | os.PathLike | None = None,
    results: tuple[str, ...] = (),
) -> Iterator[None]:
    """Run a CLI's body: any of `errors` ends it with one line `<prog>: error: ...` on stderr
    and exit status 2. On any failure the run directory is removed if it was new (held only
    Hydra's files when the run started) and none of the `results` files was written into it
    since, so a failed run leaves no litter and a partly written result stays."""
    folder = Path(run_dir) if run_dir is not None else None
    fresh = folder is not None and (not folder.exists() or _only_hydra_files(folder))
    root = Path(runs_root) if runs_root is not None else None

    def clean() -> None:
        if fresh and not any((folder / name).exists() for name in results):
            remove_run_dir(folder, root)

    try:
        yield
    except errors as e:
        clean()
        msg = e.args[0] if isinstance(e, KeyError) and e.args else str(e)
        print(f"{prog}: error: {' '.join(str(msg).split())}", file=sys.stderr)
        if _multirun():  # Hydra records the job's failure and goes on with the sweep's others
            raise
        raise SystemExit(2) from None
    except BaseException:
        clean()
        raise


def _multirun() -> bool:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN


def hydra_run_dir() -> Path | None:
    """The current Hydra job's output directory (None outside a Hydra app)."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return None
    return Path(HydraConfig.get().runtime.output_dir)
