"""Command lines for train.py (`cli.train`) and eval.py (`cli.eval`); the scripts only call them.

Every PPO setting is a flag (`--num_envs 4096`), every task setting a `--task.` flag
(`--task.reward.dist_scale 10`, `--task.object_xy_range 0.1,0.1`), and `--config FILE` reads a JSON
file of the same shape as a run's config.json ({"ppo": {...}, "task": {...}}); flags win over it.
Each flag takes either spelling, dashes or underscores (`--num-envs`, `--init_from`); --help shows
one. Bad input is one line on stderr and exit code 2, before anything compiles.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import typing
from pathlib import Path
from typing import Any, Sequence


class OneLineParser(argparse.ArgumentParser):
    """argparse, but an error is a single line on stderr and exit code 2, and a flag may be
    spelt with dashes or underscores."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        sys.exit(2)

    def parse_args(self, args: Sequence[str] | None = None, namespace=None):
        known = {s for action in self._actions for s in action.option_strings}
        return super().parse_args(
            [_spelling(a, known) for a in (sys.argv[1:] if args is None else args)], namespace)


def _spelling(arg: str, known: set[str]) -> str:
    """`arg` as the parser spells its flag: --num-envs for --num_envs and the other way about."""
    if not arg.startswith("--"):
        return arg
    name, eq, value = arg.partition("=")
    if name in known:
        return arg
    for other in (name[:2] + name[2:].replace("-", "_"), name[:2] + name[2:].replace("_", "-")):
        if other in known:
            return other + eq + value
    return arg


def fail(prog: str, message: str) -> typing.NoReturn:
    sys.stderr.write(f"{prog}: error: {message}\n")
    sys.exit(2)


def add_dataclass_flags(parser, cls, prefix: str = "") -> None:
    """A --PREFIX<field> flag for every field of a config dataclass (nested ones dotted), its help
    from the field's metadata."""
    for field in dataclasses.fields(cls):
        default = field.default if field.default is not dataclasses.MISSING else None
        if field.default_factory is not dataclasses.MISSING:
            nested = field.default_factory()
            if dataclasses.is_dataclass(nested):
                add_dataclass_flags(parser, type(nested), f"{prefix}{field.name}.")
                continue
            default = nested
        kind = str(field.type).replace("typing.", "")
        parser.add_argument(f"--{prefix}{field.name}", dest=f"{prefix}{field.name}", default=None,
                            metavar="V", help=f"{field.metadata.get('help', '')} "
                                              f"[{kind}, default {default}]".lstrip())


def collect(args: argparse.Namespace, prefix: str) -> dict[str, Any]:
    """The flags given (not None) whose names start with prefix, without it."""
    return {k[len(prefix):]: v for k, v in vars(args).items()
            if k.startswith(prefix) and v is not None}


def flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    """{"reward": {"lift": 2}} -> {"reward.lift": 2}."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def read_config_file(prog: str, path: str) -> tuple[dict, dict, str | None]:
    """(ppo changes, task changes, preset name) of a --config file; one line and exit 2 if bad."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        fail(prog, f"config file not found: {path}")
    except (OSError, ValueError) as err:
        fail(prog, f"config file {path} is not JSON: {err}")
    # A run's own config.json works too: its other keys (start step, versions) are ignored.
    if not isinstance(data, dict) or not ({"ppo", "task", "preset"} & set(data)):
        fail(prog, f"config file {path} must hold an object with 'ppo', 'task' and/or 'preset'")
    for key in ("ppo", "task"):
        if not isinstance(data.get(key, {}), dict):
            fail(prog, f"config file {path}: '{key}' must be an object of settings, got "
                       f"{json.dumps(data[key])}")
    if not isinstance(data.get("preset", ""), str):
        fail(prog, f"config file {path}: 'preset' must be a name, got {json.dumps(data['preset'])}")
    return data.get("ppo", {}), data.get("task", {}), data.get("preset")
