"""Download the learned backends' checkpoints (``rigor weights fetch``) and verify them before use.

Hub models: ``huggingface_hub`` gives the file URLs and metadata (``HF_ENDPOINT`` picks another hub or a
mirror); SALAD comes from its release URL. Both download through ``*.part`` files that a later run resumes
with an HTTP Range request. Every file is checked before it is kept: its size against what the server
announced, its full sha256 against the hub's file metadata (the LFS object id; files stored in git carry
none) and against the prefix this project pins (:mod:`rigor.backends.weights`). A file that fails is
removed and the error says what to do.
"""
from __future__ import annotations

import logging
import os
import re
import urllib.request
from dataclasses import dataclass
from pathlib import Path

from rigor.backends.weights import DA3_NESTED, GROUNDING_DINO, SALAD, SAM2, KnownWeights, sha256_file
from rigor.errors import WeightsFetchError

log = logging.getLogger(__name__)
SALAD_URL = "https://github.com/serizba/salad/releases/download/v1.0.0/dino_salad.ckpt"
_SHA256 = re.compile(r"^[0-9a-f]{64}$")


@dataclass(frozen=True)
class HubModel:
    """Files of one hub repository, saved under ``DIR/<subdir>``; ``config_key`` is set to that folder."""

    repo_id: str
    files: tuple[str, ...]
    known: KnownWeights
    subdir: str
    config_key: str
    revision: str = "main"


HUB_MODELS = {
    "da3": (HubModel("depth-anything/DA3NESTED-GIANT-LARGE-1.1", ("config.json", "model.safetensors"), DA3_NESTED,
                     "DA3NESTED-GIANT-LARGE-1.1", "predictor.da3.weights"),),
    "grounded-sam": (
        HubModel("IDEA-Research/grounding-dino-base", ("config.json", "model.safetensors", "preprocessor_config.json",
                 "tokenizer_config.json", "tokenizer.json", "special_tokens_map.json", "vocab.txt"), GROUNDING_DINO,
                 "grounding-dino-base", "masker.grounded_sam.detector_weights"),
        HubModel("facebook/sam2.1-hiera-large", ("config.json", "model.safetensors", "preprocessor_config.json"),
                 SAM2, "sam2.1-hiera-large", "masker.grounded_sam.segmenter_weights")),
}
NAMES = ("da3", "salad", "grounded-sam")


def check_file(path: Path, size: int | None, full_sha256: str | None, pinned: str | None, what: str) -> str:
    """Verify a downloaded file; returns its sha256. Removes it and raises :class:`WeightsFetchError` when its
    size differs from ``size``, its digest from ``full_sha256`` or does not start with ``pinned``."""
    actual = path.stat().st_size
    problem = None
    if size is not None and actual != size:
        problem = f"is truncated or padded: {actual} bytes, the server announced {size}"
    else:
        digest = sha256_file(path)
        if full_sha256 and digest != full_sha256.lower():
            problem = f"has sha256 {digest}, the server's metadata says {full_sha256}"
        elif pinned and not digest.startswith(pinned.lower()):
            problem = f"has sha256 {digest[:16]}…, this project pins {pinned}… (another release?)"
    if problem:
        path.unlink()
        raise WeightsFetchError(f"{what} {problem}; the file was removed: run `rigor weights fetch` again, and if "
                                "it fails the same way the source changed (see docs/backends.md)")
    return digest


def fetch_hub_model(model: HubModel, directory: Path) -> Path:
    """Download ``model``'s files into ``directory/model.subdir`` and verify each; returns that folder.

    ``huggingface_hub`` gives each file's URL and metadata (size, sha256 of LFS files) from ``HF_ENDPOINT``;
    the bytes come through :func:`download`, which resumes across runs (``hf_hub_download`` of
    huggingface_hub 2.x discards a partial file when it fails)."""
    from huggingface_hub import get_hf_file_metadata, hf_hub_url

    endpoint = os.environ.get("HF_ENDPOINT") or None
    target = directory / model.subdir
    target.mkdir(parents=True, exist_ok=True)
    for name in model.files:
        what, path = f"{model.repo_id}/{name}", target / name
        url = hf_hub_url(model.repo_id, name, revision=model.revision, endpoint=endpoint)
        try:
            meta = get_hf_file_metadata(url)
        except Exception as exc:  # network and HTTP errors of the hub client
            raise WeightsFetchError(f"cannot reach {url} ({type(exc).__name__}: {exc}); check the network or "
                                    "HF_ENDPOINT and run the command again") from exc
        etag = (meta.etag or "").lower()
        full = etag if _SHA256.match(etag) else None
        if path.is_file() and path.stat().st_size == meta.size and (full is None or sha256_file(path) == full):
            log.info("%s already here", what)
            continue
        download(url, path, meta.size, full, model.known.files.get(name), what)
        log.info("%s verified", what)
    return target


def download(url: str, path: Path, size: int | None, full_sha256: str | None, pinned: str | None, what: str,
             chunk_bytes: int = 1 << 20) -> Path:
    """Download ``url`` to ``path`` through ``path.part``, resuming what a broken download left (HTTP Range),
    then :func:`check_file` (``size`` or the announced length, ``full_sha256``, the ``pinned`` prefix)."""
    part = path.with_name(path.name + ".part")
    have = part.stat().st_size if part.exists() else 0
    req = urllib.request.Request(url, headers={"Range": f"bytes={have}-"} if have else {})
    total = size
    try:
        with urllib.request.urlopen(req, timeout=60) as resp:
            resumed = resp.status == 206
            total = size if size is not None else _total_size(resp, have if resumed else 0)
            with open(part, "ab" if resumed else "wb") as f:
                while block := resp.read(chunk_bytes):
                    f.write(block)
    except Exception as exc:
        raise _broke_off(what, part, total, f" ({type(exc).__name__}: {exc})") from exc
    if total is not None and part.stat().st_size < total:  # the server closed early without an error
        raise _broke_off(what, part, total, "")
    check_file(part, total, full_sha256, pinned, what)
    part.replace(path)
    return path


def _broke_off(what: str, part: Path, total: int | None, why: str) -> WeightsFetchError:
    got = part.stat().st_size if part.exists() else 0
    return WeightsFetchError(f"downloading {what} broke off at {got} of {total or '?'} bytes{why}; run the "
                             f"command again: it resumes from {part}")


def _total_size(resp, offset: int) -> int | None:
    rng = resp.headers.get("Content-Range")
    if rng and "/" in rng and rng.rsplit("/", 1)[1].isdigit():
        return int(rng.rsplit("/", 1)[1])
    length = resp.headers.get("Content-Length")
    return offset + int(length) if length and length.isdigit() else None


def fetch(name: str, directory: str | Path, salad_url: str = SALAD_URL) -> dict[str, str]:
    """Fetch the checkpoints of backend ``name`` (one of :data:`NAMES`) into ``directory``; returns the
    config keys to record (``{key: path}``)."""
    d = Path(directory).expanduser().resolve()
    d.mkdir(parents=True, exist_ok=True)
    if name == "salad":
        # a release URL publishes no digest: the announced size and the pinned prefix verify it
        path = download(salad_url, d / "dino_salad.ckpt", None, None, SALAD.files["dino_salad.ckpt"], salad_url)
        return {SALAD.config_key: str(path)}
    if name not in HUB_MODELS:
        raise WeightsFetchError(f"unknown checkpoint {name!r}: choose one of {', '.join(NAMES)}")
    return {m.config_key: str(fetch_hub_model(m, d)) for m in HUB_MODELS[name]}
