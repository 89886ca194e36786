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


def set_threads(threads: int) -> None:
    import numba

    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))

