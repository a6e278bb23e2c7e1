"""The effective config: preset, then YAML file, then dotted overrides; and the presets as validated configs.

Every way in fails with a :class:`ConfigError` that names the place (file, dotted field) and what to do.
"""
from __future__ import annotations

import difflib
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from rigor.config.presets import PRESET_SUMMARIES, PRESETS
from rigor.config.schema import RigorConfig
from rigor.errors import ConfigError

FIELDS_DOC = "docs/configuration.md"


def deep_merge(base: dict, over: dict) -> dict:
    """``over`` laid on ``base``: mappings merge key by key, anything else replaces (neither is modified)."""
    out = dict(base)
    for k, v in over.items():
        out[k] = deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def nested_to_dotted(nested: dict, prefix: str = "") -> dict[str, Any]:
    """``{"verify": {"scale_max": 1.3}}`` -> ``{"verify.scale_max": 1.3}`` (the inverse of dotted_to_nested)."""
    out: dict[str, Any] = {}
    for key, value in nested.items():
        name = f"{prefix}{key}"
        out.update(nested_to_dotted(value, name + ".") if isinstance(value, dict) else {name: value})
    return out


def dotted_to_nested(overrides: dict[str, Any]) -> dict:
    """``{"verify.scale_max": 1.3}`` -> ``{"verify": {"scale_max": 1.3}}``.

    Keys apply in order, each on top of the ones before (mappings merge, anything else replaces), as the
    layers of :func:`load_config` do. Raises ConfigError for a key with an empty part (``verify..x``)."""
    nested: dict = {}
    for key, value in overrides.items():
        parts = key.split(".") if isinstance(key, str) else [""]
        if not all(parts):
            raise ConfigError(f"bad override key {key!r}: expected section.field, e.g. verify.scale_max")
        nested = deep_merge(nested, _nest(parts, value))
    return nested


def _nest(parts: list[str], value: Any) -> dict:
    for p in reversed(parts):
        value = {p: value}
    return value


def load_config(preset: str = "paper", yaml_path: str | Path | None = None,
                overrides: dict[str, Any] | None = None) -> RigorConfig:
    """Build the effective config: preset, then YAML file, then dotted overrides."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    doc = deep_merge({"preset": preset}, PRESETS[preset])
    if yaml_path is not None:
        doc = deep_merge(doc, _read_yaml(Path(yaml_path)))
    doc = deep_merge(doc, dotted_to_nested(overrides or {}))
    try:
        return RigorConfig.model_validate(doc)
    except ValidationError as exc:
        raise ConfigError(validation_message(exc)) from exc


def _read_yaml(path: Path) -> dict:
    try:
        loaded = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read config {path}: {exc}") from exc
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise ConfigError(f"cannot read config {path}: invalid YAML{where}: "
                          f"{getattr(exc, 'problem', None) or exc}") from exc
    if loaded is None:
        return {}
    if not isinstance(loaded, dict):
        raise ConfigError(f"config {path} must be a mapping of sections at the top level (e.g. "
                          f"'verify: {{scale_max: 1.3}}'), not a {type(loaded).__name__}")
    return loaded


def validation_message(exc: ValidationError, model: type[BaseModel] = RigorConfig) -> str:
    """One line for the first error of ``exc``: the dotted place, what is wrong, what to do."""
    errors = exc.errors()
    first = errors[0]
    loc = [str(p) for p in first["loc"]]
    where = ".".join(loc)
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    if first["type"] == "extra_forbidden":
        known = list(getattr(_model_at(model, loc[:-1]), "model_fields", ()))
        close = difflib.get_close_matches(loc[-1], known, n=1)
        hint = f"did you mean {close[0]!r}?" if close else f"known fields: {', '.join(known)}"
        return f"unknown config field {where}: {hint} (see {FIELDS_DOC}){more}"
    at = f" at {where}" if where else ""
    value = first.get("input")
    got = "" if isinstance(value, dict) else f" (got {repr(value)[:80]})"  # a section's dict says nothing
    return f"invalid config{at}: {first['msg']}{got}{more}"


def _model_at(model: type[BaseModel], loc: list[str]) -> type[BaseModel] | None:
    """The section class at a dotted place (None where the place is not a section)."""
    for part in loc:
        field = model.model_fields.get(part)
        model = field.annotation if field is not None else None
        if not (isinstance(model, type) and issubclass(model, BaseModel)):
            return None
    return model


def _validated_presets() -> Mapping[str, RigorConfig]:
    if set(PRESETS) != set(PRESET_SUMMARIES):
        raise ConfigError("rigor/config/presets.py: PRESETS and PRESET_SUMMARIES must name the same presets")
    out = {}
    for name in PRESETS:
        try:
            out[name] = load_config(name)
        except ConfigError as exc:
            raise ConfigError(f"built-in preset {name!r} does not validate ({exc}); fix rigor/config/presets.py")
    return MappingProxyType(out)


# Every preset as a validated, frozen RigorConfig, built at import: a broken preset fails every import.
PRESET_CONFIGS: Mapping[str, RigorConfig] = _validated_presets()


def preset_config(name: str) -> RigorConfig:
    """The validated config of a named preset (= ``load_config(name)``, with no YAML and no overrides)."""
    if name not in PRESET_CONFIGS:
        raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(PRESET_CONFIGS)}")
    return PRESET_CONFIGS[name]
