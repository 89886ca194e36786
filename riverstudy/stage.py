"""What every stage CLI shares: the validated config, threads, the user-facing error, and the
roles of its path arguments (``INPUT``, ``OUTPUT``, ...), from which ``check_stage_paths`` refuses
an output that is one of the stage's inputs or another of its outputs, or a directory, before the
stage runs (``riverstudy.cli.main`` calls it for every stage)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Callable

from riverstudy.config import load_config
from riverstudy.io.atomic import output_path_problem
from riverstudy.io.paths import file_identity, missing_reason


class StageError(RuntimeError):
    """A stage failed for a reason the user can act on (bad input, unstable run).

    Defined here, not in ``riverstudy.cli``: under ``python -m riverstudy.cli`` that module
    is loaded twice (as ``__main__`` too), which would give two distinct classes.
    """


class PathRole:
    """The ``type=`` of a path argument: it leaves the value as it is and tells ``check_stage_paths``
    what the path is. ``named``: the values are ``NAME=PATH``; ``default``: the path an output gets
    when the option is not given, from the other arguments (it is filled in before the check);
    ``suffixes``: the value is a stem, the files are the stem with each suffix."""

    def __init__(self, kind: str, named: bool = False, default: Callable[[argparse.Namespace], str] | None = None,
                 suffixes: tuple[str, ...] = ()):
        self.kind, self.named, self.default, self.suffixes = kind, named, default, tuple(suffixes)
        self.__name__ = f"{kind} path"  # argparse names the type in its messages

    def __call__(self, text: str) -> str:
        return text

    def derived(self, default: Callable[[argparse.Namespace], str]) -> "PathRole":
        return PathRole(self.kind, self.named, default, self.suffixes)

    def stem(self, *suffixes: str) -> "PathRole":
        return PathRole(self.kind, self.named, self.default, suffixes)

    def paths_of(self, value: str) -> list[str]:
        path = value.partition("=")[2] if self.named and "=" in value else value
        return [str(Path(path).with_suffix(suffix)) for suffix in self.suffixes] if self.suffixes else [path]


INPUT = PathRole("input")
NAMED_INPUT = PathRole("input", named=True)  # NAME=PATH
OUTPUT = PathRole("output")
OUTPUT_FOLDER = PathRole("output folder")


def stage_paths(actions, args: argparse.Namespace) -> dict[str, list[tuple[str, str]]]:
    """(option, path) of every path argument of a stage, by kind; unset derived outputs are filled in."""
    paths: dict[str, list[tuple[str, str]]] = {}
    for action in actions:
        role = action.type
        if not isinstance(role, PathRole):
            continue
        value = getattr(args, action.dest, None)
        if value is None and role.default is not None:
            value = role.default(args)
            setattr(args, action.dest, value)
        if value is None:
            continue
        option = action.option_strings[-1] if action.option_strings else action.dest
        for item in value if isinstance(value, list) else [value]:
            paths.setdefault(role.kind, []).extend((option, path) for path in role.paths_of(item))
    return paths


def check_stage_paths(actions, args: argparse.Namespace) -> None:
    """Refuse, before the stage runs: an input that is a symbolic link loop; an output that is a
    directory, or that is (or resolves to) one of the inputs or another output."""
    paths = stage_paths(actions, args)
    inputs, outputs = paths.get("input", []), paths.get("output", []) + paths.get("output folder", [])
    for option, path in inputs:
        reason = missing_reason(path)
        if reason and "loop" in reason:
            raise StageError(f"{option} {path} {reason}")
    seen: dict[tuple, tuple[str, str]] = {}
    for option, path in inputs:
        seen.setdefault(file_identity(path), (option, path))
    for option, path in outputs:
        if (option, path) not in paths.get("output folder", []):
            problem = output_path_problem(path)
            if problem:
                raise StageError(f"{option} {path} {problem}")
        other = seen.get(file_identity(path))
        if other is not None:
            kind = "input" if other in inputs else "output"
            raise StageError(f"{option} {path} is the same file as the {kind} {other[0]} {other[1]}: a stage never "
                             f"writes over its own {kind}s; choose another path")
        seen[file_identity(path)] = (option, path)


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, type=INPUT,
                        help="study config YAML (validated against the schema)")
    parser.add_argument("--threads", type=int, default=None, help="Numba threads (default: study.threads)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config key (dotted path, YAML value), e.g. method_b.groups=8; repeatable")


def load_stage_config(args: argparse.Namespace) -> dict:
    """Load and validate the config, then set the Numba thread count from the caller."""
    config = load_config(args.config, getattr(args, "overrides", None))
    threads = args.threads if getattr(args, "threads", None) else config["study"]["threads"]
    set_threads(threads)
    return config


def split_assignment(option: str, text: str, form: str = "NAME=VALUE", name_optional: bool = False) -> tuple[str, str]:
    """One ``NAME=VALUE`` argument of ``option``, both parts non-empty (``form`` names them in the
    error); with ``name_optional``, a bare ``VALUE`` gives ``("", VALUE)``."""
    name, sep, value = text.partition("=")
    if not sep and name_optional:
        return "", text
    if not sep or not name or not value:
        raise StageError(f"{option} {text!r}: expected {form} with both parts non-empty")
    return name, value


def named_arguments(option: str, items: list[str], form: str = "NAME=VALUE") -> dict[str, str]:
    """The ``NAME=VALUE`` arguments of a repeatable ``option`` by name, in order; a name given twice
    is an error."""
    named: dict[str, str] = {}
    for item in items:
        name, value = split_assignment(option, item, form)
        if name in named:
            raise StageError(f"{option}: {name!r} given twice")
        named[name] = value
    return named


def set_threads(threads: int) -> None:
    """Numba's thread count from the caller (Snakemake does not set it), capped at what Numba may use.

    A stage that has not imported Numba (tables, figures, the report) is not made to import it
    (a third of a second) for this: the count goes to ``NUMBA_NUM_THREADS``, which Numba reads when
    it is first imported, so a kernel imported later runs on the same count.
    """
    numba = sys.modules.get("numba")
    if numba is not None:
        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
        return
    # what numba.config.NUMBA_NUM_THREADS will be: the variable if set, else the CPUs this process may use
    preset = os.environ.get("NUMBA_NUM_THREADS", "")
    if preset.isdigit() and int(preset) > 0:
        available = int(preset)
    else:
        available = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    os.environ["NUMBA_NUM_THREADS"] = str(max(1, min(int(threads), available)))

