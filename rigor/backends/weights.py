"""Checkpoint discovery, sha256 verification and strict loading for the learned backends.

Nothing here downloads. A missing checkpoint raises :class:`WeightsMissingError` with the one message
format of :func:`missing_weights_message`: the files expected, their sha256 (where the published file is
known), where to get them and the config key to set. Only 8-hex-digit prefixes of the published sha256 are
known to us, so verification compares prefixes; the full digest of what was loaded
enters the backend ``identity`` (and so every cache key).
"""
from __future__ import annotations

import hashlib
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

from rigor.errors import WeightsMissingError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class KnownWeights:
    """A published checkpoint: its files (name -> sha256 prefix or None), source and licence."""

    name: str
    files: dict = field(default_factory=dict)
    source: str = ""
    licence: str = ""
    config_key: str = ""


DA3_NESTED = KnownWeights(
    name="DA3NESTED-GIANT-LARGE-1.1",
    files={"config.json": "09adf894", "model.safetensors": "8ebe871a"},
    source="https://huggingface.co/depth-anything/DA3NESTED-GIANT-LARGE-1.1 (6.76 GiB)",
    licence="CC BY-NC 4.0", config_key="predictor.da3.weights")
SALAD = KnownWeights(
    name="dino_salad.ckpt", files={"dino_salad.ckpt": "6b3f1720"},
    source="https://github.com/serizba/salad/releases/download/v1.0.0/dino_salad.ckpt (~340 MiB)",
    licence="see the serizba/salad release", config_key="descriptor.salad.weights")
GROUNDING_DINO = KnownWeights(
    name="grounding-dino-base", files={"config.json": None, "model.safetensors": None},
    source="https://huggingface.co/IDEA-Research/grounding-dino-base (with its tokenizer files)",
    licence="Apache-2.0", config_key="masker.grounded_sam.detector_weights")
SAM2 = KnownWeights(
    name="sam2.1-hiera-large", files={"config.json": None, "model.safetensors": None},
    source="https://huggingface.co/facebook/sam2.1-hiera-large (transformers format)",
    licence="Apache-2.0", config_key="masker.grounded_sam.segmenter_weights")

_SHA_CACHE: dict[tuple, str] = {}


def sha256_file(path: str | os.PathLike, chunk_bytes: int = 1 << 22) -> str:
    """Full hex sha256 of a file, memoised per process by (path, size, mtime) (6.8 GB takes ~15 s)."""
    p = Path(path)
    st = p.stat()
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _SHA_CACHE:
        h = hashlib.sha256()
        with open(p, "rb") as fh:
            while block := fh.read(chunk_bytes):
                h.update(block)
        _SHA_CACHE[key] = h.hexdigest()
    return _SHA_CACHE[key]


def verify_sha256(actual: str, expected: str | None) -> str:
    """``"verified"`` if ``actual`` starts with ``expected``, ``"mismatch"`` if not, ``"unknown"`` without one."""
    if not expected:
        return "unknown"
    return "verified" if actual.lower().startswith(expected.lower()) else "mismatch"


def missing_weights_message(known: KnownWeights, where: str | None, missing: list[str] | None = None) -> str:
    """The one "missing weights" message: what is expected, where to get it, which config key to set."""
    files = ", ".join(f"{n} (sha256 {s}…)" if s else n for n, s in known.files.items())
    place = f"'{where}' lacks {', '.join(missing or list(known.files))}" if where else "no path is configured"
    return (f"{known.name} weights missing: {place}. Expected {files} from {known.source}; "
            f"place them locally and set {known.config_key}=PATH (see docs/backends.md)")


def require_files(known: KnownWeights, directory: str | None, names: list[str] | None = None) -> Path:
    """Fail fast unless ``directory`` holds every file in ``names`` (default: all of ``known.files``)."""
    names = names or list(known.files)
    if directory is None:
        raise WeightsMissingError(missing_weights_message(known, None))
    d = Path(directory).expanduser()
    missing = [n for n in names if not (d / n).is_file()]
    if missing:
        raise WeightsMissingError(missing_weights_message(known, str(d), missing))
    return d


def require_file(known: KnownWeights, path: str | None) -> Path:
    """Fail fast unless the single-file checkpoint ``path`` exists."""
    if path is None:
        raise WeightsMissingError(missing_weights_message(known, None))
    p = Path(path).expanduser()
    if not p.is_file():
        raise WeightsMissingError(missing_weights_message(known, str(p), [p.name]))
    return p


def hash_and_verify(known: KnownWeights, files: dict[str, Path]) -> dict:
    """sha256 every file; returns ``{name: {"sha256", "status"}}`` and logs a warning on a mismatch.

    A mismatch is not an error: it may be another valid release (the digest still enters the identity).
    """
    out = {}
    for name, path in files.items():
        digest = sha256_file(path)
        status = verify_sha256(digest, known.files.get(name))
        if status == "mismatch":
            log.warning("%s: %s has sha256 %s, expected %s… (%s); continuing with it", known.name, path,
                        digest[:16], known.files.get(name), known.source)
        out[name] = {"sha256": digest, "status": status}
    return out


def _short(keys: list[str], n: int = 6) -> str:
    head = ", ".join(keys[:n])
    return head + (f" … (+{len(keys) - n} more)" if len(keys) > n else "")


def strict_load(module, state_dict: dict, what: str) -> None:
    """``module.load_state_dict(state_dict, strict=True)`` with a :class:`WeightsMissingError` naming the
    missing, unexpected and wrongly shaped keys (never a silent ``strict=False``)."""
    own = module.state_dict()
    missing = sorted(k for k in own if k not in state_dict)
    unexpected = sorted(k for k in state_dict if k not in own)
    shaped = sorted(k for k in own if k in state_dict and tuple(own[k].shape) != tuple(state_dict[k].shape))
    if missing or unexpected or shaped:
        parts = []
        if missing:
            parts.append(f"{len(missing)} missing key(s): {_short(missing)}")
        if unexpected:
            parts.append(f"{len(unexpected)} unexpected key(s): {_short(unexpected)}")
        if shaped:
            parts.append(f"{len(shaped)} shape mismatch(es): " + _short(
                [f"{k} {tuple(state_dict[k].shape)}!={tuple(own[k].shape)}" for k in shaped]))
        raise WeightsMissingError(f"{what} does not match the model ({'; '.join(parts)}); "
                                  "the checkpoint is for another architecture or is truncated")
    module.load_state_dict(state_dict, strict=True)
