"""Filesystem side of the artifact store: one small wrapper over a local directory or an fsspec URL.

Local directories (a plain path or ``file://``) use ``os`` calls, so a publish is an atomic ``rename``.
Anything else (``memory://``, ``s3://``, ``gs://`` ... when the user has the fsspec driver installed) goes
through fsspec; there a publish is "write everything, then the completion marker last" because object
stores have no atomic directory rename.

Storage options (endpoint, credentials, ...) are the fsspec driver's keyword arguments: given by the
caller, else (for URLs, not local paths) the JSON object in ``$RIGOR_STORE_OPTIONS`` (what
``--store-options`` sets), else none; the driver's own defaults apply beneath (s3fs/botocore read
``AWS_ENDPOINT_URL``, ``AWS_ACCESS_KEY_ID``, ``AWS_SECRET_ACCESS_KEY``, ``AWS_PROFILE``, ...). On ``s3://``
the listings cache is off by default (other workers write to the same prefix, and a cached listing would
hide their artifacts), and so is s3fs's split download of large objects (ours are far below its 50 MB).
"""
from __future__ import annotations

import json
import logging
import os
import shutil
import threading
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any

import fsspec
from fsspec.implementations.local import LocalFileSystem

from rigor.errors import ArtifactError, ConfigError
from rigor.io.store_cas import S3Conditional, conditional_writes
from rigor.io.store_layout import list_local

if TYPE_CHECKING:
    import zarr

log = logging.getLogger(__name__)

STORE_OPTIONS_ENV = "RIGOR_STORE_OPTIONS"
BUCKET_PROTOCOLS = {"s3", "s3a", "gs", "gcs", "az", "abfs", "abfss"}  # the first path part is a bucket
_PROBE_LOCK = threading.Lock()


def parse_store_options(text: str, source: str = STORE_OPTIONS_ENV) -> dict[str, Any]:
    """A JSON object of fsspec storage options, e.g. ``{"endpoint_url": "http://minio:9000"}``."""
    try:
        opts = json.loads(text)
    except ValueError as exc:
        raise ConfigError(f"{source} must be a JSON object of storage options, e.g. "
                          f'\'{{"endpoint_url": "http://host:9000"}}\' ({exc})') from None
    if not isinstance(opts, dict):
        raise ConfigError(f"{source} must be a JSON object of storage options, not {type(opts).__name__}")
    return opts


def storage_options_for(url: str, given: dict[str, Any] | None) -> dict[str, Any]:
    """The storage options a store at ``url`` opens with (see the module docstring)."""
    env = os.environ.get(STORE_OPTIONS_ENV) if "://" in url and not url.startswith("file://") else None
    opts = dict(given) if given is not None else (parse_store_options(env) if env else {})
    if url.startswith(("s3://", "s3a://")):
        opts.setdefault("use_listings_cache", False)
        opts.setdefault("max_concurrency", 1)  # else s3fs asks each object's size (a HEAD) before reading it
    return opts


class StoreFS:
    """Paths and file operations below one store root.

    Args:
        url: a local directory (created on first write) or an fsspec URL.
        storage_options: passed to fsspec (credentials, endpoint) for remote URLs.
    """

    def __init__(self, url: str | os.PathLike, storage_options: dict[str, Any] | None = None) -> None:
        text = os.fspath(url)
        self.storage_options = storage_options_for(text, storage_options)
        try:
            self.fs, root = fsspec.core.url_to_fs(text, **self.storage_options)
        except (ImportError, ValueError) as exc:
            raise ArtifactError(f"cannot open artifact store {text!r}: {exc} "
                                "(install the fsspec driver for this URL, e.g. s3fs for s3://)") from exc
        self.is_local = isinstance(self.fs, LocalFileSystem)
        self.root = str(Path(root).resolve()) if self.is_local else root.rstrip("/")
        self._cas: S3Conditional | None | bool = False  # False: not probed yet

    def conditional(self) -> S3Conditional | None:
        """The store's conditional writes (probed once, rigor.io.store_cas), None when it has none."""
        with _PROBE_LOCK:  # module-wide: a StoreFS stays picklable, and probes are rare
            if self._cas is False:
                self._cas = None if self.is_local else conditional_writes(self.fs, self.join(".locks"),
                                                                          self.url(self.root))
            return self._cas

    def check_reachable(self) -> None:
        """Raise ArtifactError when a remote store's bucket (or top folder) cannot be reached."""
        protocols = {self.fs.protocol} if isinstance(self.fs.protocol, str) else set(self.fs.protocol)
        if self.is_local or not protocols & BUCKET_PROTOCOLS:
            return
        top = self.root.split("/", 1)[0]
        if not self.fs.exists(top):
            raise ArtifactError(f"artifact store {self.url(self.root)}: {top!r} does not exist or cannot be "
                                "reached: create the bucket, or check the endpoint and credentials "
                                "(AWS_ENDPOINT_URL, AWS_ACCESS_KEY_ID, ... or --store-options)")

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

    def listdir(self, path: str) -> set[str]:
        """The names (not paths) directly below the folder ``path``; empty when it does not exist. One
        ``os.scandir`` locally, one listing request on an object store."""
        if self.is_local:
            return list_local(path)
        self.fs.invalidate_cache(path)  # s3fs keeps listings: another worker may have written since
        try:
            return {p.rstrip("/").rsplit("/", 1)[-1] for p in self.fs.ls(path, detail=False)}
        except FileNotFoundError:
            return set()

    def read_text(self, path: str) -> str:
        if self.is_local:
            return Path(path).read_text()
        return self.fs.cat_file(path).decode()  # one GET (open() would ask HEAD, then list when missing)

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
        """A zarr v3 store object for the group at ``path`` (zarr is imported here, not with the module: reading
        markers, as ``rigor status`` does, needs none of it)."""
        from zarr.storage import FsspecStore, LocalStore

        if self.is_local:
            return LocalStore(path, read_only=read_only)
        return FsspecStore.from_url(self.fs.unstrip_protocol(path), read_only=read_only,
                                    storage_options=self.storage_options or None)

    def open_group(self, path: str, *, mode: str) -> zarr.Group:
        import zarr

        return zarr.open_group(store=self.zarr_store(path, read_only=(mode == "r")), mode=mode,
                               zarr_format=3)  # every artifact is v3: no probing for v2 metadata
