"""Settings of the deform methods: read from the validated config, defaults only from the schema."""

from __future__ import annotations

import dataclasses

from riverstudy.config import load_schema, validate_config
from riverstudy.deform.correction.method import CorrectionSettings
from riverstudy.deform.field.method import FieldSettings
from riverstudy.deform.pca.method import FitOptions, PcaSettings
from riverstudy.deform.transfer.method import TransferSettings

CONFIG = validate_config({"study": {"name": "t", "seed": 3}, "terrain": {}})


def schema_defaults(section: str) -> dict:
    return {key: spec["default"] for key, spec in load_schema()["properties"][section]["properties"].items()}


def python_defaults(cls) -> dict:
    return {field.name: field.default for field in dataclasses.fields(cls) if field.default is not dataclasses.MISSING}


def test_field_settings_hold_every_method_a_key_as_configured():
    settings = FieldSettings.from_config(CONFIG["method_a"], CONFIG["study"]["seed"])
    assert dataclasses.asdict(settings) == dict(CONFIG["method_a"], seed=3)
    assert set(CONFIG["method_a"]) == set(schema_defaults("method_a"))
    assert python_defaults(FieldSettings) == {}
    assert settings.correspondence_source == "sampled"


def test_pca_settings_hold_every_method_b_key_as_configured():
    settings = PcaSettings.from_config(CONFIG["method_b"])
    assert dataclasses.asdict(settings) == CONFIG["method_b"] == schema_defaults("method_b")
    assert python_defaults(PcaSettings) == {}


def test_fit_options_defaults_are_the_schema_defaults():
    defaults = python_defaults(FitOptions)
    assert defaults == {key: schema_defaults("method_b")[key] for key in defaults}
    assert "min_std" not in defaults  # the schema gives it in particle radii (min_std_dev)
    radius = 0.01
    options = FitOptions.from_config(CONFIG["method_b"], radius)
    assert options == FitOptions(min_std=CONFIG["method_b"]["min_std_dev"] * radius)
    assert options == PcaSettings.from_config(CONFIG["method_b"]).fit_options(radius)


def test_correction_settings_have_no_python_defaults():
    assert python_defaults(CorrectionSettings) == {}


def test_transfer_settings_hold_every_method_c_key_and_method_as_laplace_keys_as_configured():
    settings = TransferSettings.from_config(CONFIG["method_c"], CONFIG["method_a"])
    method_a = CONFIG["method_a"]
    laplace = {"laplace_solver": method_a["solver"], **{key: method_a[key] for key in (
        "cg_preconditioner", "cg_tolerance", "cg_max_iterations", "direct_max_unknowns")}}
    assert dataclasses.asdict(settings) == dict(CONFIG["method_c"], **laplace)
    assert CONFIG["method_c"] == schema_defaults("method_c")
    assert python_defaults(TransferSettings) == {}
