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


def test_read_json_object_refuses_what_is_not_a_json_object(tmp_path):
    """The stages' reader of a diagnostics JSON (metrics' and the correction's --method-diagnostics)."""
    from riverstudy.io.json_files import read_json_object

    (tmp_path / "ok.json").write_text('{"volume_change": {"max": 1.0}}')
    assert read_json_object(tmp_path / "ok.json", "method diagnostics") == {"volume_change": {"max": 1.0}}
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(StageError, match=r"method diagnostics .*list.json must hold a JSON object, got list"):
        read_json_object(tmp_path / "list.json", "method diagnostics")
    (tmp_path / "broken.json").write_text("{not json")
    with pytest.raises(StageError, match=r"broken.json is not valid JSON"):
        read_json_object(tmp_path / "broken.json", "method diagnostics")
    with pytest.raises(FileNotFoundError, match=r"method diagnostics .*absent.json does not exist"):
        read_json_object(tmp_path / "absent.json", "method diagnostics")
