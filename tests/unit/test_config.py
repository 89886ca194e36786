"""Config validation: every kind of bad config is rejected naming the key, value and what is allowed."""

from __future__ import annotations

import pytest
import yaml

from riverstudy.config import ConfigError, load_config, validate_config


def _config(**sections):
    config = {"study": {"name": "t"}, "terrain": {}}
    config.update(sections)
    return config


def test_shipped_configs_validate(repo_root):
    for name in ("tiny", "quick", "paper"):
        config = load_config(repo_root / "workflows" / "config" / f"{name}.yaml")
        assert config["study"]["name"] == name


def test_defaults_are_filled_recursively():
    config = validate_config(_config())
    assert config["simulation"]["resolutions"]["high"] > 0
    assert config["terrain"]["emitter"]["width_fraction"] > 0
    assert config["method_b"]["binning"] == "equal_width"
    # defaults inside user-named mappings (deformations) too
    config = validate_config(_config(deformations={"d": {"change": {"slope": 0.01}}}))
    assert config["deformations"]["d"]["strength"] == 1.0
    assert config["deformations"]["d"]["add_bends"] == []


def test_unknown_key_is_named_with_allowed_keys():
    with pytest.raises(ConfigError, match=r"unknown key\(s\) 'radius' in simulation; allowed keys: .*resolutions"):
        validate_config(_config(simulation={"radius": 0.01}))


def test_unknown_top_level_key():
    with pytest.raises(ConfigError, match=r"unknown key\(s\) 'simulations' in the top level"):
        validate_config(_config(simulations={}))


def test_wrong_type_names_key_value_and_type():
    with pytest.raises(ConfigError, match=r"key 'method_b.groups': value 'many' has the wrong type; expected integer"):
        validate_config(_config(method_b={"groups": "many"}))


@pytest.mark.parametrize(
    "section, key, value, pattern",
    [
        ("simulation", "frame_rate", 0, r"key 'simulation.frame_rate': value 0 is out of range; allowed: > 0"),
        ("method_b", "groups", 0, r"key 'method_b.groups': value 0 is out of range; allowed: >= 1"),
        ("simulation", "cfl", 1.5, r"key 'simulation.cfl': value 1.5 is out of range; allowed: <= 1"),
    ],
)
def test_out_of_range(section, key, value, pattern):
    with pytest.raises(ConfigError, match=pattern):
        validate_config(_config(**{section: {key: value}}))


def test_negative_radius_is_rejected():
    with pytest.raises(ConfigError, match=r"key 'simulation.resolutions.high': value -0.01 is out of range"):
        validate_config(_config(simulation={"resolutions": {"high": -0.01}}))


def test_enum_lists_allowed_values():
    with pytest.raises(ConfigError, match=r"key 'method_a.splat': value 'cubic' is not allowed; allowed values: \['nearest', 'trilinear'\]"):
        validate_config(_config(method_a={"splat": "cubic"}))


def test_missing_required_section():
    with pytest.raises(ConfigError, match="'study' is a required property"):
        validate_config({"terrain": {}})


def test_low_resolution_must_be_coarser_than_high():
    with pytest.raises(ConfigError, match=r"simulation.resolutions.low': value 0.005 must be larger"):
        validate_config(_config(simulation={"resolutions": {"low": 0.005, "high": 0.01}}))


def test_lattice_too_coarse_for_the_channel():
    with pytest.raises(ConfigError, match=r"method_a.lattice_spacing': value 0.5 is too coarse"):
        validate_config(_config(method_a={"lattice_spacing": 0.5}))


def test_correction_dead_band_must_stay_within_the_tolerance():
    with pytest.raises(ConfigError, match=r"correction.dead_band': value 0.002 exceeds the correction tolerance 0.001"):
        validate_config(_config(correction={"tolerance": 0.001, "dead_band": 0.002}))
    with pytest.raises(ConfigError, match=r"dead_band': value 0.001 exceeds the correction tolerance 0.0005"):
        validate_config(_config(correction={"dead_band": 0.001}))  # tolerance null: simulation.density_tolerance
    validate_config(_config(correction={"tolerance": 0.001, "dead_band": 0.001}))


def test_missing_correspondence_file_is_named(tmp_path):
    missing = str(tmp_path / "pairs.csv")
    with pytest.raises(ConfigError, match="method_a.correspondence_file': file .*pairs.csv' does not exist"):
        validate_config(_config(method_a={"correspondence_file": missing}))


def test_malformed_yaml_names_the_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("study: {name: x\nterrain: [")
    with pytest.raises(ConfigError, match=r"bad.yaml' is not valid YAML"):
        load_config(path)


def test_missing_config_file(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "none.yaml")


def test_all_errors_reported_at_once():
    with pytest.raises(ConfigError) as info:
        validate_config(_config(method_b={"groups": 0}, simulation={"frames": "x"}))
    assert "method_b.groups" in str(info.value) and "simulation.frames" in str(info.value)


def test_validation_does_not_mutate_input():
    config = _config()
    snapshot = yaml.safe_dump(config)
    validate_config(config)
    assert yaml.safe_dump(config) == snapshot


def test_overrides_are_applied_and_validated(repo_root):
    path = repo_root / "workflows" / "config" / "tiny.yaml"
    config = load_config(path, ["method_b.groups=9", "deformations.bend.strength=2.5", "simulation.resolutions.low=0.03"])
    assert config["method_b"]["groups"] == 9
    assert config["deformations"]["bend"]["strength"] == 2.5
    assert config["simulation"]["resolutions"]["low"] == 0.03
    with pytest.raises(ConfigError, match=r"key 'method_b.groups': value 0 is out of range"):
        load_config(path, ["method_b.groups=0"])
    with pytest.raises(ConfigError, match=r"unknown key\(s\) 'grups'"):
        load_config(path, ["method_b.grups=3"])
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        load_config(path, ["method_b.groups"])


@pytest.mark.parametrize("text, number", [("1e-6", 1e-6), ("1.5e6", 1.5e6), ("-2E+3", -2000.0), ("5e-3", 0.005)])
def test_an_override_in_exponent_form_is_the_number_yaml_11_would_read_as_text(text, number):
    from riverstudy.config import apply_overrides, yaml11_number

    assert yaml.safe_load(text) == text  # the YAML 1.1 pitfall this guards against
    config = apply_overrides({"study": {"name": "t"}}, [f"method_a.cg_tolerance={text}"])
    assert config["method_a"]["cg_tolerance"] == number
    assert yaml.safe_load(yaml11_number(number)) == number


def test_a_number_yaml_read_as_text_gets_an_error_that_says_how_to_write_it():
    with pytest.raises(ConfigError, match=r"'method_a.cg_tolerance': value '1e-6' is text, not a number.*1\.0e-06"):
        validate_config({"study": {"name": "t"}, "terrain": {}, "method_a": {"cg_tolerance": "1e-6"}})
