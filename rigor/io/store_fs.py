"""Filesystem side of the artifact store: one small wrapper over a local directory or an fsspec URL.

Local directories (a plain path or ``file://``) use ``os`` calls, so a publish is an atomic ``rename``.
Anything else (``memory://``, ``s3://``, ``gs://`` ... when the user has the fsspec driver installed) goes
through fsspec; there a publish is "write everything, then the completion marker last" because object
stores have no atomic directory rename.
"""
from __future__ import annotations

import json
import logging
import os
import shutil
import uuid
from pathlib import Path
from typing import Any

import fsspec
import zarr
from fsspec.implementations.local import LocalFileSystem
from zarr.storage import FsspecStore, LocalStore

from rigor.errors import ArtifactError

log = logging.getLogger(__name__)


class StoreFS:
    """Paths and file operations below one store root.

    Args:
        url: a local directory (created on first write) or an fsspec URL.
        storage_options: passed to fsspec (credentials, endpoint) for remote URLs.
    """

    def __init__(self, url: str | os.PathLike, storage_options: dict[str, Any] | None = None) -> None:
        self.storage_options = dict(storage_options or {})
        text = os.fspath(url)
        try:
            self.fs, root = fsspec.core.url_to_fs(text, **self.storage_options)
        except (ImportError, ValueError) as exc:
            raise ArtifactError(f"cannot open artifact store {text!r}: {exc} "
                                "(install the fsspec driver for this URL, e.g. s3fs for s3://)") from exc
        self.is_local = isinstance(self.fs, LocalFileSystem)
        self.root = str(Path(root).resolve()) if self.is_local else root.rstrip("/")

    # --- paths ----------------------------------------------------------------------------------------
    def join(self, *parts: str) -> str:
        return "/".join([self.root, *parts])

    def url(self, path: str) -> str:
        """A URL that names ``path`` for humans and other processes (plain path when local)."""
        return path if self.is_local else self.fs.unstrip_protocol(path)

    def local_path(self) -> Path | None:
        """The root as a ``Path`` when the store is a local directory, else None."""
        return Path(self.root) if self.is_local else None

    # --- small files ----------------------------------------------------------------------------------
    def exists(self, path: str) -> bool:
        return os.path.exists(path) if self.is_local else self.fs.exists(path)

    def read_text(self, path: str) -> str:
        if self.is_local:
            return Path(path).read_text()
        with self.fs.open(path, "r") as f:
            return f.read()

    def write_text(self, path: str, text: str) -> None:
        """Write a small file so that readers see either nothing or the whole text."""
        if self.is_local:
            os.makedirs(os.path.dirname(path), exist_ok=True)
            tmp = f"{path}.tmp-{uuid.uuid4().hex[:8]}"
            with open(tmp, "w") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        else:  # one PUT of a small object is atomic on object stores
            self.fs.makedirs(path.rsplit("/", 1)[0], exist_ok=True)
            with self.fs.open(path, "w") as f:
                f.write(text)

    def read_json(self, path: str) -> Any:
        return json.loads(self.read_text(path))

    def mtime(self, path: str) -> float | None:
        """Modification time in seconds since the epoch, None when missing or unknown."""
        try:
            if self.is_local:
                return os.stat(path).st_mtime
            info = self.fs.info(path)
        except FileNotFoundError:
            return None
        stamp = info.get("mtime") or info.get("LastModified") or info.get("created")
        return stamp.timestamp() if hasattr(stamp, "timestamp") else (float(stamp) if stamp else None)

    # --- directories ----------------------------------------------------------------------------------
    def remove(self, path: str) -> None:
        """Delete a file or a directory tree; missing is fine."""
        if self.is_local:
            if os.path.isdir(path):
                shutil.rmtree(path, ignore_errors=True)
            elif os.path.lexists(path):
                os.remove(path)
        elif self.fs.exists(path):
            self.fs.rm(path, recursive=True)

    def publish(self, tmp: str, final: str) -> bool:
        """Move a finished local temporary directory into place; False if ``final`` already exists.

        Only meaningful on local stores (remote writes go straight to ``final``, marker last).
        """
        os.makedirs(os.path.dirname(final), exist_ok=True)
        try:
            os.rename(tmp, final)  # atomic on POSIX; fails if final is a non-empty directory
            return True
        except OSError:
            if not os.path.exists(final):
                raise
            shutil.rmtree(tmp, ignore_errors=True)
            return False

    def quarantine(self, path: str, reason: str) -> None:
        """Take a bad artifact out of the way so that it is recomputed, never read again.

        Local: moved to ``<root>/.quarantine/`` (kept for inspection). Remote: deleted.
        """
        if not self.exists(path):
            return
        if self.is_local:
            rel = os.path.relpath(path, self.root).replace(os.sep, "__")
            dest = self.join(".quarantine", f"{rel}.{uuid.uuid4().hex[:8]}")
            os.makedirs(os.path.dirname(dest), exist_ok=True)
            try:
                os.rename(path, dest)
            except OSError:
                self.remove(path)
        else:
            self.remove(path)
        log.warning("artifact %s quarantined: %s", self.url(path), reason)

    def zarr_store(self, path: str, *, read_only: bool) -> Any:
        """A zarr v3 store object for the group at ``path``."""
        if self.is_local:
            return LocalStore(path, read_only=read_only)
        return FsspecStore.from_url(self.fs.unstrip_protocol(path), read_only=read_only,
                                    storage_options=self.storage_options or None)

    def open_group(self, path: str, *, mode: str) -> zarr.Group:
        return zarr.open_group(store=self.zarr_store(path, read_only=(mode == "r")), mode=mode,
                               zarr_format=3 if mode != "r" else None)
