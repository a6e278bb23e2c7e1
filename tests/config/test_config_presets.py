"""Presets are validated RigorConfig objects (rigor/config/presets.py, loading.py): each equals the defaults
plus exactly its overrides, and the YAML file and --set still lie on top of it field by field."""
from __future__ import annotations

import pytest
from pydantic import ValidationError

from rigor.config import (PRESET_CONFIGS, PRESET_SUMMARIES, PRESETS, RigorConfig, load_config, nested_to_dotted,
                          preset_config)
from rigor.config import loading
from rigor.errors import ConfigError


@pytest.mark.parametrize("name", list(PRESETS))
def test_each_preset_is_the_defaults_plus_exactly_its_overrides(name):
    cfg = preset_config(name)
    assert isinstance(cfg, RigorConfig) and cfg.preset == name and name in PRESET_SUMMARIES
    assert cfg is PRESET_CONFIGS[name] and cfg == load_config(name)
    defaults = nested_to_dotted(RigorConfig().model_dump())
    fields = nested_to_dotted(cfg.model_dump())
    changed = {k for k, v in fields.items() if v != defaults[k]} - {"preset"}
    overrides = nested_to_dotted(PRESETS[name])
    assert changed == set(overrides), "a preset override that equals the default does nothing: drop it"
    assert all(fields[k] == v for k, v in overrides.items())


def test_preset_values_are_the_papers_settings_and_the_baselines():
    assert preset_config("paper") == RigorConfig()
    fast = preset_config("fast")
    assert (fast.render.width_px, fast.render.height_px) == (384, 256)
    assert (fast.predictor.simulated.process_width_px, fast.predictor.simulated.process_height_px) == (252, 168)
    assert preset_config("sequential").retrieval.mode == "none"
    legacy = preset_config("legacy")
    assert legacy.retrieval.mode == "single_view" and not legacy.verify.enabled
    assert legacy.retrieval.max_per_window is None and RigorConfig().retrieval.max_per_window == 2  # the budget
    for name in ("sequential", "legacy", "no-repair"):
        assert preset_config(name).repair.action == "detect"
        assert not preset_config(name).repair.repair_loop_predictions


def test_preset_configs_are_read_only():
    with pytest.raises(TypeError):
        PRESET_CONFIGS["mine"] = RigorConfig()  # type: ignore[index]
    with pytest.raises(ValidationError):
        preset_config("fast").render.width_px = 1  # frozen sections


def test_yaml_then_set_lie_on_top_of_the_preset(tmp_path):
    path = tmp_path / "over.yaml"
    path.write_text("render: {width_px: 500}\nverify:\n  scale_max: 1.3\n")
    cfg = load_config("fast", path, {"render.width_px": 600})
    assert cfg.render.width_px == 600 and cfg.verify.scale_max == 1.3  # --set wins over YAML
    assert cfg.render.height_px == 256 and cfg.predictor.simulated.process_width_px == 252  # fast kept
    assert cfg.preset == "fast" and preset_config("fast").render.width_px == 384  # the preset is untouched


def test_a_noise_preset_on_top_refills_the_error_fields_the_preset_did_not_set():
    """Presets compose as overrides, not as dumped configs: the simulator's noise preset still applies."""
    sim = load_config("fast", overrides={"predictor.simulated.noise": "perfect"}).predictor.simulated
    assert sim.process_width_px == 252 and sim.noise == "perfect"
    assert sim.depth_noise_sigma_log == 0.0 and sim.rig_p_one_outlier == 0.0
    assert preset_config("fast").predictor.simulated.rig_p_one_outlier > 0


def test_unknown_preset_names_the_choices():
    with pytest.raises(ConfigError, match="unknown preset 'fastest'; choose one of paper, fast"):
        preset_config("fastest")


def test_a_broken_builtin_preset_fails_validation_by_name(monkeypatch):
    monkeypatch.setitem(loading.PRESETS, "broken", {"verify": {"scale_min": 2.0}})
    monkeypatch.setitem(loading.PRESET_SUMMARIES, "broken", "for this test")
    with pytest.raises(ConfigError, match=r"built-in preset 'broken' does not validate .*scale_min \(2.0\)"):
        loading._validated_presets()
    monkeypatch.delitem(loading.PRESET_SUMMARIES, "broken")
    with pytest.raises(ConfigError, match="PRESET_SUMMARIES"):
        loading._validated_presets()
