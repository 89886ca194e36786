"""Tables in three renderings: CSV with provenance (machines), Markdown and LaTeX (humans, the paper).

Every CSV the stages write starts with ``# key: value`` comment lines (``provenance_header``:
seed, package versions, creation time, inputs; ``write_table`` adds the config's SHA-256 and
path); ``read_table`` (``pandas.read_csv(path, comment="#")``) skips them. Labels and names
written into tables therefore must not contain ``#`` (``check_name``).

``markdown_table`` is the one Markdown writer (aligned pipe tables, or the plain unpadded
rendering of the study summary), ``latex_table`` the one LaTeX writer; ``write_renderings``
writes a table as ``STEM.csv``, ``STEM.md`` and ``STEM.tex``. Given ``digits``, both writers
show every number with that many significant digits (``significant``: trailing zeros kept,
no exponent between 10^-4 and 10^6, "× 10⁻⁵" beyond), so a column reads alike; the values are
the table's, only their rendering differs.
"""

from __future__ import annotations

import csv
import hashlib
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import yaml

from riverstudy.io.atomic import atomic_output, atomic_outputs, write_text_atomic
from riverstudy.io.paths import missing_reason
from riverstudy.io.provenance import provenance_header

if TYPE_CHECKING:
    import pandas as pd  # imported where a table is read or rendered: a stage that only writes rows needs none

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


def write_csv(path: str | os.PathLike, table: pd.DataFrame | list[dict] | dict, header: str = "") -> None:
    """Write ``table`` as CSV (no index) under ``header`` (``# key: value`` lines), atomically.

    ``table`` is a DataFrame, or for a stage that needs no pandas otherwise rows (one dict per row: a
    simulation's diagnostics) or columns (a dict of equal-length arrays: method B's groups), written
    as ``pandas.DataFrame(table).to_csv`` would write them.
    """
    with atomic_output(path) as tmp:
        with open(tmp, "w", newline="") as handle:
            handle.write(header)
            if isinstance(table, dict):
                lengths = {len(column) for column in table.values()}
                if len(lengths) > 1:
                    raise ValueError(f"{path}: columns of different lengths {sorted(lengths)}")
                _write_rows(handle, [dict(zip(table, row)) for row in zip(*table.values())], list(table))
            elif isinstance(table, list):
                _write_rows(handle, table)
            else:
                table.to_csv(handle, index=False)


def _csv_cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)  # pandas writes NaN as an empty cell
    return str(value)


def _write_rows(handle, rows: list[dict], columns: list | None = None) -> None:
    if columns is None:
        columns = list(dict.fromkeys(key for row in rows for key in row))  # every key, in order of appearance
    writer = csv.writer(handle, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows([_csv_cell(row.get(column)) for column in columns] for row in rows)


def write_table(path: str | os.PathLike, table: pd.DataFrame, config: dict, **provenance) -> None:
    """Write ``table`` as CSV under the provenance lines of ``config`` and ``provenance``, atomically."""
    header = provenance_header(config, config.get("study", {}).get("seed"), config_sha256=config_digest(config),
                               **provenance)
    write_csv(path, table, header)


def read_table(path: str | os.PathLike, required_columns=()) -> pd.DataFrame:
    """Read a table written by ``write_table`` (or any CSV); check its columns."""
    path = Path(path)
    missing = missing_reason(path)
    if missing:
        raise FileNotFoundError(f"table {path} {missing}")
    import pandas as pd

    try:
        table = pd.read_csv(path, comment="#")
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not a readable CSV table: {err}") from err
    missing = [column for column in required_columns if column not in table.columns]
    if missing:
        raise ValueError(f"{path}: missing column(s) {missing}; has {list(table.columns)}")
    return table


def as_bool(values: pd.Series) -> pd.Series:
    """A CSV column of True/False (or 1/0) as booleans; missing values are False."""
    if values.dtype == bool:
        return values
    return values.astype(str).str.strip().str.lower().isin({"true", "1", "1.0", "yes"})


_SUPERSCRIPTS = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")


def significant(value, digits: int = 3, latex: bool = False) -> str:
    """``value`` with ``digits`` significant digits, trailing zeros kept (0.660, 0.634, 12.0).

    Integers (and numbers of 10^digits and more, rounded to a whole number) are written in full;
    magnitudes below 10^-4 as "4.25 × 10⁻⁵" (``latex``: ``$4.25 \\times 10^{-5}$``); NaN is
    blank, infinity "∞", booleans "yes"/"no", text as it is.
    """
    if value is None:
        return ""
    if isinstance(value, str):
        return value
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    number = float(value)
    if math.isnan(number):
        return ""
    if math.isinf(number):
        return ("$\\infty$" if latex else "\u221e") if number > 0 else ("$-\\infty$" if latex else "\u2212\u221e")
    if number == 0.0:
        return "0"
    exponent = math.floor(math.log10(abs(float(f"{number:.{digits - 1}e}"))))  # after rounding: 9.996 -> 10.0
    if exponent >= digits - 1:
        return f"{number:.0f}"
    if exponent >= -4:
        return f"{number:.{digits - 1 - exponent}f}"
    mantissa = f"{number / 10.0 ** exponent:.{digits - 1}f}"
    if latex:
        return f"${mantissa} \\times 10^{{{exponent}}}$"
    return f"{mantissa} \u00d7 10{str(exponent).translate(_SUPERSCRIPTS)}"


def _whole(column: pd.Series) -> bool:
    """A float column holding only whole numbers (counts read back with blanks), shown as integers."""
    import pandas as pd

    if not pd.api.types.is_float_dtype(column):
        return False
    known = column[np.isfinite(column.to_numpy(dtype=float))]
    return len(known) > 0 and bool((known == np.round(known)).all()) and bool((known.abs() < 1e15).all())


def display_cells(table: pd.DataFrame, digits: int = 3, latex: bool = False) -> pd.DataFrame:
    """Every cell of ``table`` as the text a reader sees (``significant``); the columns that hold
    numbers are returned too, for right alignment."""
    cells = {}
    for name in table.columns:
        column = table[name]
        if _whole(column):
            cells[name] = [significant(int(v), digits) if np.isfinite(v) else significant(v, digits, latex)
                           for v in column]
        else:
            cells[name] = [significant(v, digits, latex) for v in column]
    import pandas as pd

    return pd.DataFrame(cells, columns=table.columns, index=table.index)


def numeric_columns(table: pd.DataFrame) -> list:
    import pandas as pd

    return [name for name in table.columns
            if pd.api.types.is_numeric_dtype(table[name]) and not pd.api.types.is_bool_dtype(table[name])]


def markdown_table(table: pd.DataFrame, float_format: str = ".3g", aligned: bool = True,
                   digits: int | None = None) -> str:
    """A GitHub-style Markdown table; floats formatted with ``float_format``, NaN cells blank.

    ``aligned``: a pipe table padded to column widths with numbers right-aligned (tabulate, the
    report's and Table 1's rendering); otherwise one unpadded line per row with ``---`` rules
    (``summary.md``). ``digits``: every number with that many significant digits instead
    (``significant``), numeric columns right-aligned.
    """
    if digits is not None:
        numbers = set(numeric_columns(table))
        cells = display_cells(table, digits)
        cells.columns = [str(name).replace("|", "\\|") for name in table.columns]
        align = ["right" if name in numbers else "left" for name in table.columns]
        return cells.to_markdown(index=False, disable_numparse=True, colalign=align) + "\n"
    if aligned:
        # NaN cells mean "not applicable": blank, not "nan" (tabulate blanks only None)
        blanked = table.astype(object).where(table.notna(), None)
        return blanked.to_markdown(index=False, floatfmt=float_format, missingval="") + "\n"

    def cell(value) -> str:
        if isinstance(value, float):
            return "" if value != value else format(value, float_format)
        return str(value)

    lines = ["| " + " | ".join(str(c) for c in table.columns) + " |",
             "|" + "|".join(" --- " for _ in table.columns) + "|"]
    for row in table.itertuples(index=False):
        lines.append("| " + " | ".join(cell(v) for v in row) + " |")
    return "\n".join(lines) + "\n"


def latex_table(table: pd.DataFrame, caption: str = "", label: str = "", float_format: str = "{:.3g}",
                digits: int | None = None) -> str:
    """A booktabs-style LaTeX table (``hrules``); NaN cells blank, labels and headers escaped.
    ``digits``: every number with that many significant digits (``significant``)."""
    numbers = table.select_dtypes("number").columns
    if digits is not None:
        numbers = numeric_columns(table)
        styler = display_cells(table, digits, latex=True).style.hide(axis="index")
        column_format = "".join("r" if name in numbers else "l" for name in table.columns)
    else:
        styler = table.style.hide(axis="index").format(float_format, subset=numbers, na_rep="")
        column_format = None
    styler = (styler.format(escape="latex", subset=[c for c in table.columns if c not in numbers])  # labels hold _ and #
              .format_index(escape="latex", axis=1))
    return styler.to_latex(caption=caption or None, label=label or None, hrules=True, position="htbp",
                           column_format=column_format)


def write_renderings(stem: str | os.PathLike, table: pd.DataFrame, caption: str = "", label: str = "",
                     header: str = "") -> list[Path]:
    """Write ``stem.csv`` (under ``header``), ``stem.md`` and ``stem.tex`` atomically, together; return the paths."""
    stem = Path(stem)
    paths = [stem.with_suffix(".csv"), stem.with_suffix(".md"), stem.with_suffix(".tex")]
    with atomic_outputs(*paths) as (csv, markdown, latex):
        write_csv(csv, table, header)
        write_text_atomic(markdown, markdown_table(table, digits=3))
        write_text_atomic(latex, latex_table(table, caption=caption, label=label, digits=3))
    return paths
