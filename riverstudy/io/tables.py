"""CSV tables with provenance: ``# key: value`` comment lines, then the table.

Every CSV the metrics stages write starts with the lines of ``provenance_header`` (seed,
package versions, creation time, inputs, the config's SHA-256 and path); ``read_table``
(``pandas.read_csv(path, comment="#")``) skips them. Labels and names written into tables
therefore must not contain ``#``.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pandas as pd
import yaml

from riverstudy.io.atomic import atomic_output
from riverstudy.io.provenance import provenance_header

FORBIDDEN_NAME_CHARACTERS = "#,=\n\r\""


def config_digest(config: dict) -> str:
    """SHA-256 of the validated config (defaults filled), to tell which config made a table."""
    return hashlib.sha256(yaml.safe_dump(config, sort_keys=True).encode()).hexdigest()


def check_name(kind: str, name: str) -> str:
    """Labels and terrain names go into CSV cells and ``LABEL=...`` arguments: keep them plain."""
    if not name or any(char in name for char in FORBIDDEN_NAME_CHARACTERS):
        raise ValueError(
            f"{kind} {name!r} is not allowed: it must be non-empty and contain none of "
            f"{FORBIDDEN_NAME_CHARACTERS!r}"
        )
    return name


def write_table(path: str | os.PathLike, table: pd.DataFrame, config: dict, **provenance) -> None:
    """Write ``table`` as CSV under provenance comment lines, atomically."""
    header = provenance_header(config, config.get("study", {}).get("seed"), config_sha256=config_digest(config),
                               **provenance)
    with atomic_output(path) as tmp:
        with open(tmp, "w", newline="") as handle:
            handle.write(header)
            table.to_csv(handle, index=False)


def read_table(path: str | os.PathLike, required_columns=()) -> pd.DataFrame:
    """Read a table written by ``write_table`` (or any CSV); check its columns."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"table {path} does not exist")
    try:
        table = pd.read_csv(path, comment="#")
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not a readable CSV table: {err}") from err
    missing = [column for column in required_columns if column not in table.columns]
    if missing:
        raise ValueError(f"{path}: missing column(s) {missing}; has {list(table.columns)}")
    return table


def markdown_table(table: pd.DataFrame, digits: int = 3) -> str:
    """A plain GitHub-style Markdown rendering (numbers to ``digits`` significant digits)."""

    def cell(value) -> str:
        if isinstance(value, float):
            return "" if value != value else f"{value:.{digits}g}"
        return str(value)

    lines = ["| " + " | ".join(str(c) for c in table.columns) + " |",
             "|" + "|".join(" --- " for _ in table.columns) + "|"]
    for row in table.itertuples(index=False):
        lines.append("| " + " | ".join(cell(v) for v in row) + " |")
    return "\n".join(lines) + "\n"
