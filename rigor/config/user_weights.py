"""The user's weights file: where ``rigor weights fetch`` recorded the checkpoints it downloaded, so that
``rigor run`` and ``rigor doctor`` find them without flags.

A YAML mapping of dotted config keys to paths (``predictor.da3.weights: /data/weights/DA3...``) at
``$RIGOR_WEIGHTS_FILE``, else ``~/.config/rigor/weights.yaml``. A key applies to a run only when the run uses
that backend and neither ``--config`` nor a flag set it (:func:`weights_overrides`), so a simulated run's
cache keys never see it.
"""
from __future__ import annotations

import os
from pathlib import Path

import yaml

from rigor.errors import ConfigError

# config key -> (section.kind field, the kind that reads the key)
KEYS = {"predictor.da3.weights": ("predictor", "da3"), "descriptor.salad.weights": ("descriptor", "salad"),
        "masker.grounded_sam.detector_weights": ("masker", "grounded-sam"),
        "masker.grounded_sam.segmenter_weights": ("masker", "grounded-sam")}


def weights_file() -> Path:
    """The user's weights file (it may not exist)."""
    env = os.environ.get("RIGOR_WEIGHTS_FILE")
    return Path(env).expanduser() if env else Path.home() / ".config" / "rigor" / "weights.yaml"


def read_weights_file(path: Path | None = None) -> dict[str, str]:
    """The recorded ``{config key: path}`` ({} without a file)."""
    path = path or weights_file()
    if not path.is_file():
        return {}
    try:
        doc = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: unreadable weights file ({exc}); fix or delete it") from exc
    if not isinstance(doc, dict) or any(k not in KEYS for k in doc):
        raise ConfigError(f"{path}: expected a mapping with keys among {', '.join(KEYS)}; fix or delete it")
    return {k: str(v) for k, v in doc.items()}


def record_weights(updates: dict[str, str], path: Path | None = None) -> Path:
    """Merge ``updates`` into the weights file (written atomically); returns its path."""
    path = path or weights_file()
    doc = {**read_weights_file(path), **updates}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(yaml.safe_dump(doc, sort_keys=True))
    tmp.replace(path)
    return path


def weights_overrides(cfg, recorded: dict[str, str]) -> dict[str, str]:
    """The recorded keys that ``cfg`` (a RigorConfig) uses and leaves unset."""
    out = {}
    for key, (section, kind) in KEYS.items():
        if key not in recorded or getattr(cfg, section).kind != kind:
            continue
        node = cfg
        for part in key.split("."):
            node = getattr(node, part)
        if node is None:
            out[key] = recorded[key]
    return out
