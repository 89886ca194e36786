"""Tables in three renderings: CSV (machines), Markdown and LaTeX (humans, the paper)."""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from riverstudy.io.atomic import write_csv_atomic, write_text_atomic


def to_markdown(table: pd.DataFrame, float_format: str = ".3g") -> str:
    # NaN cells mean "not applicable": blank, not "nan" (tabulate blanks only None)
    blanked = table.astype(object).where(table.notna(), None)
    return blanked.to_markdown(index=False, floatfmt=float_format, missingval="") + "\n"


def to_latex(table: pd.DataFrame, caption: str = "", label: str = "", float_format: str = "{:.3g}") -> str:
    numbers = table.select_dtypes("number").columns
    styler = (table.style.hide(axis="index")
              .format(float_format, subset=numbers, na_rep="")
              .format(escape="latex", subset=[c for c in table.columns if c not in numbers])  # labels hold _ and #
              .format_index(escape="latex", axis=1))
    return styler.to_latex(caption=caption or None, label=label or None, hrules=True, position="htbp")


def write_table(table: pd.DataFrame, stem: str | os.PathLike, caption: str = "", label: str = "",
                header: str = "") -> list[Path]:
    """Write ``stem.csv``, ``stem.md`` and ``stem.tex`` atomically; return the paths.

    ``header`` (``# key: value`` lines, e.g. ``provenance_header``) starts the CSV; read it back
    with ``pandas.read_csv(path, comment="#")``.
    """
    stem = Path(stem)
    paths = [stem.with_suffix(".csv"), stem.with_suffix(".md"), stem.with_suffix(".tex")]
    if header:
        write_text_atomic(paths[0], header + table.to_csv(index=False))
    else:
        write_csv_atomic(paths[0], table)
    write_text_atomic(paths[1], to_markdown(table))
    write_text_atomic(paths[2], to_latex(table, caption=caption, label=label))
    return paths
