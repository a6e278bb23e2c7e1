"""Every way load_config refuses an input: a ConfigError naming the place (file, dotted field) and the fix."""
from __future__ import annotations

import pytest

from rigor.config import PRESETS, RigorConfig, dotted_to_nested, load_config, nested_to_dotted
from rigor.errors import ConfigError


def _yaml(tmp_path, text: str | bytes):
    path = tmp_path / "config.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


def test_unknown_preset():
    with pytest.raises(ConfigError, match="unknown preset 'Paper'; choose one of paper, fast, sequential"):
        load_config("Paper")


@pytest.mark.parametrize("make, why", [
    (lambda tmp: tmp / "missing.yaml", "No such file"),
    (lambda tmp: tmp, "Is a directory"),
    (lambda tmp: _yaml(tmp, "verify: {scale_max: 1.3\n"), r"invalid YAML \(line 2, column 1\): expected ','"),
    (lambda tmp: _yaml(tmp, b"verify:\n  scale_max: \xff\xfe\n"), "can't decode"),
])
def test_unreadable_yaml_file(tmp_path, make, why):
    path = make(tmp_path)
    with pytest.raises(ConfigError, match=f"cannot read config {path}: .*{why}"):
        load_config("paper", path)


@pytest.mark.parametrize("text, kind", [("- verify\n- graph\n", "list"), ("1.3\n", "float"), ("fast\n", "str")])
def test_yaml_that_is_not_a_mapping(tmp_path, text, kind):
    with pytest.raises(ConfigError, match=f"must be a mapping of sections at the top level .*not a {kind}"):
        load_config("paper", _yaml(tmp_path, text))


def test_an_empty_yaml_file_changes_nothing(tmp_path):
    assert load_config("fast", _yaml(tmp_path, "# nothing yet\n")) == load_config("fast")


@pytest.mark.parametrize("overrides, message", [
    ({"verify.scale_max": "abc"}, "invalid config at verify.scale_max: Input should be a valid number, "
                                  "unable to parse string as a number (got 'abc')"),
    ({"render.fov_deg": 200}, "invalid config at render.fov_deg: Input should be less than 170 (got 200)"),
    ({"retrieval.mode": "loops"},
     "invalid config at retrieval.mode: Input should be 'cyclic', 'single_view' or 'none' (got 'loops')"),
    ({"render.width_px": 1, "render.height_px": 2},
     "invalid config at render.width_px: Input should be greater than or equal to 16 (got 1) (and 1 more)"),
])
def test_invalid_value_names_the_dotted_field_and_the_value(overrides, message):
    with pytest.raises(ConfigError) as info:
        load_config("paper", overrides=overrides)
    assert str(info.value) == message


@pytest.mark.parametrize("text, message", [
    ("verify: {scale_maxx: 1.3}\n", "unknown config field verify.scale_maxx: did you mean 'scale_max'?"),
    ("verfiy: {scale_max: 1.3}\n", "unknown config field verfiy: did you mean 'verify'?"),
    ("predictor: {simulated: {noize: gentle}}\n", "unknown config field predictor.simulated.noize: did you mean "
                                                  "'noise'?"),
    ("graph: {zzz: 1}\n", "unknown config field graph.zzz: known fields: weights, fix_scale, scale_prior_sigma_log"),
])
def test_unknown_field_is_refused_with_the_nearest_name(tmp_path, text, message):
    with pytest.raises(ConfigError) as info:
        load_config("paper", _yaml(tmp_path, text))
    assert str(info.value).startswith(message) and "docs/configuration.md" in str(info.value)


@pytest.mark.parametrize("key", ["verify..scale_max", ".verify", "verify.", ""])
def test_override_key_with_an_empty_part(key):
    with pytest.raises(ConfigError, match=f"bad override key {key!r}: expected section.field"):
        load_config("paper", overrides={key: 1})


@pytest.mark.parametrize("overrides, message", [
    ({"verify": 3}, "invalid config at verify: Input should be a valid dictionary or instance of VerifyConfig "
                    "(got 3)"),
    ({"verify.scale_max.low": 1}, "invalid config at verify.scale_max: Input should be a valid number"),
])
def test_override_that_does_not_fit_the_schema(overrides, message):
    with pytest.raises(ConfigError) as info:
        load_config("paper", overrides=overrides)
    assert str(info.value) == message


def test_ordered_pair_violation_reads_as_one_sentence(tmp_path):
    with pytest.raises(ConfigError) as info:
        load_config("paper", _yaml(tmp_path, "verify: {scale_min: 1.3}\n"))
    assert str(info.value) == ("invalid config at verify: scale_min (1.3) must be <= scale_max (1.25): "
                               "lower scale_min or raise scale_max")
    with pytest.raises(ConfigError) as info:
        load_config("paper", overrides={"verify.cross_side.min_mutual": 30001})
    assert str(info.value) == ("invalid config at verify.cross_side: min_mutual (30001) must be <= max_points "
                               "(30000): lower min_mutual or raise max_points")
    load_config("paper", overrides={"verify.scale_min": 1.25, "verify.cross_side.min_mutual": 30000})  # equal: fine


def test_overrides_apply_in_order_and_mappings_merge():
    nested = dotted_to_nested({"render.width_px": 1, "render": {"height_px": 2}, "verify.cross_side": 3,
                               "verify.cross_side.enabled": False})
    assert nested == {"render": {"width_px": 1, "height_px": 2}, "verify": {"cross_side": {"enabled": False}}}
    cfg = load_config("fast", overrides={"render": {"width_px": 200}})
    assert (cfg.render.width_px, cfg.render.height_px) == (200, 256)  # a mapping merges into the preset's


def test_dotted_and_nested_round_trip():
    for preset in PRESETS.values():
        assert dotted_to_nested(nested_to_dotted(preset)) == preset
    full = RigorConfig().model_dump()
    assert dotted_to_nested(nested_to_dotted(full)) == full
