"""Where an artifact lives below a store root, and which keys are complete, without the store's dependencies.

The layout (``<kind>/<key[:2]>/<key>.zarr/`` with the marker :data:`MARKER` written last, or
``<kind>/<key[:2]>/<key>.json``; rigor/io/store.py describes it) is decided here, in the standard library
only, so that ``rigor status`` answers "is this pending unit already in the store?" for a local store
without importing numpy, pydantic and fsspec (a third of a second at every call; issue 13).
:class:`rigor.io.store.ArtifactStore` uses the same functions.
"""
from __future__ import annotations

import os
import re
from collections.abc import Callable, Iterable
from pathlib import Path

from rigor.errors import ArtifactError

MARKER = ".complete"  # a zarr artifact's completion marker, written last
NAME = re.compile(r"^[A-Za-z0-9_.-]+$")  # an artifact kind or array name
KEY = re.compile(r"[0-9a-f]{8,64}")  # a content key (hex digest from make_key)


def artifact_relpath(kind: str, key: str, fmt: str) -> str:
    """``<kind>/<key[:2]>/<key>.<fmt>`` below the store root; raises ArtifactError for a bad kind or key."""
    if not NAME.match(kind) or not KEY.fullmatch(key):
        raise ArtifactError(f"bad artifact id {kind!r}/{key!r}: kind must be [A-Za-z0-9_.-]+, "
                            "key a hex digest from make_key")
    return f"{kind}/{key[:2]}/{key}.{fmt}"


def local_root(url: str) -> str | None:
    """The resolved directory of a local store URL (a plain path or ``file://``), None for any other URL
    (those need fsspec: :class:`rigor.io.store_fs.StoreFS`)."""
    if url.startswith("file://"):
        return str(Path(url[len("file://"):]).resolve())
    return None if "://" in url else str(Path(url).resolve())


def list_local(path: str) -> set[str]:
    """The names directly below the local folder ``path`` (one ``os.scandir``); empty when it is not there."""
    try:
        with os.scandir(path) as entries:
            return {e.name for e in entries}
    except (FileNotFoundError, NotADirectoryError):
        return set()


def complete_keys(root: str, kind: str, keys: Iterable[str], listdir: Callable[[str], set[str]],
                  exists: Callable[[str], bool]) -> set[str]:
    """Those of ``keys`` whose ``kind`` artifact below ``root`` is complete (its JSON file, or its zarr group
    with the marker; the marker is not read): one ``listdir`` per ``<kind>/<key[:2]>`` folder, then ``exists``
    for the marker of each zarr group that is there."""
    wanted: dict[str, list[str]] = {}
    for key in keys:
        artifact_relpath(kind, key, "json")  # validates the id
        wanted.setdefault(key[:2], []).append(key)
    found = set()
    for prefix, group in wanted.items():
        names = listdir(f"{root}/{kind}/{prefix}")
        for key in group:
            if f"{key}.json" in names or (f"{key}.zarr" in names and exists(
                    f"{root}/{artifact_relpath(kind, key, 'zarr')}/{MARKER}")):
                found.add(key)
    return found
