"""Reading the study tables that figures and report tables are made from."""

from __future__ import annotations

import pandas as pd

from riverstudy.io.tables import read_table

SUMMARY_COLUMNS = ["terrain", "label", "is_noise_floor", "wall_time_s", "truth_wall_time_s"]


def as_bool(values: pd.Series) -> pd.Series:
    """A CSV column of True/False (or 1/0) as booleans; missing values are False."""
    if values.dtype == bool:
        return values
    return values.astype(str).str.strip().str.lower().isin({"true", "1", "1.0", "yes"})


def read_summary(path, columns=()) -> pd.DataFrame:
    """The study summary of ``riverstudy summarize`` with ``columns`` required besides the basic ones."""
    table = read_table(path, SUMMARY_COLUMNS + [c for c in columns if c not in SUMMARY_COLUMNS])
    table["terrain"] = table["terrain"].fillna("").astype(str)
    table["is_noise_floor"] = as_bool(table["is_noise_floor"])
    return table
