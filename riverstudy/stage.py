"""What every stage CLI shares: the validated config, threads, the user-facing error."""

from __future__ import annotations

import argparse

from riverstudy.config import load_config


class StageError(RuntimeError):
    """A stage failed for a reason the user can act on (bad input, unstable run).

    Defined here, not in ``riverstudy.cli``: under ``python -m riverstudy.cli`` that module
    is loaded twice (as ``__main__`` too), which would give two distinct classes.
    """


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, help="study config YAML (validated against the schema)")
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
    import numba

    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))

