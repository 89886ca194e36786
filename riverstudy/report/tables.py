"""Tables in three renderings: CSV (machines), Markdown and LaTeX (humans, the paper)."""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from riverstudy.io.atomic import write_csv_atomic, write_text_atomic


def to_markdown(table: pd.DataFrame, float_format: str = ".3g") -> str:
    return table.to_markdown(index=False, floatfmt=float_format) + "\n"


def to_latex(table: pd.DataFrame, caption: str = "", label: str = "", float_format: str = "{:.3g}") -> str:
    styler = table.style.hide(axis="index").format(float_format, subset=table.select_dtypes("number").columns)
    return styler.to_latex(caption=caption or None, label=label or None, hrules=True, position="htbp")


def write_table(table: pd.DataFrame, stem: str | os.PathLike, caption: str = "", label: str = "") -> list[Path]:
    """Write ``stem.csv``, ``stem.md`` and ``stem.tex`` atomically; return the paths."""
    stem = Path(stem)
    paths = [stem.with_suffix(".csv"), stem.with_suffix(".md"), stem.with_suffix(".tex")]
    write_csv_atomic(paths[0], table)
    write_text_atomic(paths[1], to_markdown(table))
    write_text_atomic(paths[2], to_latex(table, caption=caption, label=label))
    return paths
