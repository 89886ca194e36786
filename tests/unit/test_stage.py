"""What the stage CLIs share: NAME=VALUE arguments."""

import pytest

from riverstudy.stage import StageError, named_arguments, split_assignment


def test_split_assignment():
    assert split_assignment("--stage", "fit=bench/a.tsv", "NAME=TSV") == ("fit", "bench/a.tsv")
    assert split_assignment("--x", "a=b=c") == ("a", "b=c")
    assert split_assignment("--truth-cost", "gt_bend", name_optional=True) == ("", "gt_bend")
    for bad in ("fit", "=a.tsv", "fit="):
        with pytest.raises(StageError, match=f"--stage '{bad}': expected NAME=TSV with both parts non-empty"):
            split_assignment("--stage", bad, "NAME=TSV")


def test_named_arguments_keep_order_and_refuse_a_name_twice():
    assert list(named_arguments("--extra", ["B+=b.h5", "A+=a.h5"]).items()) == [("B+", "b.h5"), ("A+", "a.h5")]
    with pytest.raises(StageError, match="--extra: 'A' given twice"):
        named_arguments("--extra", ["A=a.h5", "A=b.h5"])
