"""The Hydra commands' overrides checked before Hydra composes them: one line, exit 2.

Hydra answers an unknown group option (`prior=fancy`, `markerset=sparse7`) with a page of
search paths and exit 1, and an unknown key (`dropuot=0.2`) with "use +dropuot=0.2", which
would accept the typo. `check_overrides` finds both first, in the package's own config tree,
and says what there is, with a did-you-mean (difflib):

    motionprior-fit: error: markerset=sparse7: no such markerset (choices: cmu41, full18,
    plugin_gait, sparse6); did you mean sparse6?
"""

from __future__ import annotations

import difflib
import sys
from pathlib import Path

from motionprior.data.paths import config_dir
from motionprior.errors import ConfigError

# Hydra's flags that take a value (the next argument is not an override)
_FLAGS_WITH_VALUE = {"--cfg", "-c", "--package", "-p", "--info", "-i", "--experimental-rerun"}
# flags after which Hydra reads another config tree or prints without composing ours
_UNCHECKED = {"--config-name", "-cn", "--config-path", "-cp", "--config-dir", "-cd"}


def did_you_mean(word: str, choices: list[str]) -> str:
    """'; did you mean X?' for the closest of `choices`, or ''."""
    close = difflib.get_close_matches(word, choices, n=1, cutoff=0.7)
    return f"; did you mean {close[0]}?" if close else ""


def group_options(group: str, conf: Path | None = None) -> list[str] | None:
    """The options of config group `group` (a folder of conf/), or None if it is not one."""
    folder = (conf or config_dir()) / group
    if not folder.is_dir():
        return None
    return sorted(p.stem for p in folder.glob("*.yaml"))


def _values(override) -> list[str]:
    """The value(s) of a parsed override as strings (a sweep's every value)."""
    if override.is_sweep_override():
        return [str(v) for v in override.sweep_string_iterator()]
    return [override.get_value_element_as_str()]


def override_args(argv: list[str]) -> list[str] | None:
    """The overrides among `argv` (flags and their values dropped); None when a flag points
    Hydra at another config tree (nothing to check against)."""
    out, skip = [], False
    for arg in argv:
        if skip:
            skip = False
            continue
        if arg in _UNCHECKED or any(arg.startswith(f + "=") for f in _UNCHECKED):
            return None
        if arg.startswith("-"):
            skip = arg in _FLAGS_WITH_VALUE
            continue
        out.append(arg)
    return out


def _check_key(cfg, key: str, text: str) -> None:
    """ConfigError when `key` (a dotted path) is not in the composed `cfg`."""
    from omegaconf import DictConfig

    node, path = cfg, []
    for part in key.split("."):
        if not isinstance(node, DictConfig):
            return  # a list index or a value's attribute: left to Hydra
        if part not in node:
            where = ".".join(path)
            keys = sorted(str(k) for k in node.keys())
            full = [f"{where}.{k}" if where else k for k in keys]
            hint = did_you_mean(".".join([*path, part]), full)
            shown = ", ".join(full[:10]) + (", ..." if len(full) > 10 else "")
            raise ConfigError(f"{text}: no option {key}{hint} (options: {shown})")
        node = node._get_node(part)  # a DictConfig, or a value node (where the walk ends)
        path.append(part)


def check_overrides(argv: list[str], config_name: str) -> None:
    """Raise ConfigError (one line) for an unknown group option or key among `argv`."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    args = override_args(argv)
    if not args:
        return
    conf = config_dir()
    try:
        parsed = OverridesParser.create().parse_overrides(args)
    except HydraException:
        return  # a malformed override: Hydra's own message names it
    groups, keys = [], []
    for o, text in zip(parsed, args, strict=True):
        key = o.key_or_group
        if key.startswith("hydra") or o.is_delete():
            continue
        options = group_options(key, conf)
        if options is not None:
            for value in _values(o):
                if value != "null" and value not in options:
                    name = key.rsplit("/", 1)[-1]
                    raise ConfigError(
                        f"{key}={value}: no such {name} (choices: {', '.join(options)})"
                        + did_you_mean(value, options)
                    )
            # a sweep's first value stands for all: its options' keys are what the check needs
            groups.append(
                f"{text.split('=', 1)[0]}={_values(o)[0]}" if o.is_sweep_override() else text
            )
        elif not o.is_add() and not o.is_force_add() and o.package is None:
            keys.append((key, text))
    if not keys:
        return
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(str(conf), version_base="1.3"):
        cfg = compose(config_name, overrides=groups)
    for key, text in keys:
        _check_key(cfg, key, text)


def run_checked(prog: str, config_name: str, hydra_main) -> None:
    """Check sys.argv's overrides (exit 2 with one line on a bad one), then run `hydra_main`."""
    try:
        check_overrides(sys.argv[1:], config_name)
    except ConfigError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    hydra_main()


# -- the argparse commands: the Hydra commands' spelling of the shared options --------------

#: `key=value` as the Hydra commands spell it -> the argparse commands' flag
SHARED = {
    "prior_file": "--prior",
    "markerset": "--markerset",
    "skeleton": "--skeleton",
    "recon": "--recon",
    "threads": "--threads",
    "fps": "--fps",
    "data.root": "--root",
    "data.catalog": "--catalog",
    "out": "--out",
}


def hydra_style(argv: list[str], flags: set[str]) -> list[str]:
    """`argv` with the shared options written as the Hydra commands write them
    (`markerset=sparse6`, `prior_file=prior.pt`) turned into this command's flags (those in
    `flags`), so both spellings work in every command."""
    out = []
    for arg in argv:
        key, sep, value = arg.partition("=")
        flag = SHARED.get(key)
        if sep and not arg.startswith("-") and flag in flags:
            out += [flag, value]
        else:
            out.append(arg)
    return out


def check_group(flag: str, group: str, value: str) -> None:
    """ConfigError naming `flag` when `value` is not an option of config group `group`."""
    options = group_options(group) or []
    if value not in options:
        raise ConfigError(
            f"{flag} {value}: no such {group} (choices: {', '.join(options)})"
            + did_you_mean(value, options)
        )
