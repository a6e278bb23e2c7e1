"""Drop-folder flow: reconstruct every new capture that appears in a folder (or an fsspec URL), once.

A capture is a sub-folder holding ``capture.json`` or equirect images, or a video file. Captures are
identified by a content digest (file names + bytes), recorded in ``<out_root>/.processed.json``; a re-scan
skips every digest marked ``done``; a ``failed`` one is retried on the next scan (its error is kept). A
capture still being copied (a file changed less than ``settle_s`` ago) waits for the next scan. Scans that
overlap (a cron tick while the last scan still runs) skip: one ``<out_root>/.watch.lock`` at a time.
Outputs go to ``<out_root>/<name>-<digest[:8]>``; all captures share one artifact store.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from pathlib import Path
from typing import Any

import fsspec
from fsspec.implementations.local import LocalFileSystem
from prefect import flow, get_run_logger
from prefect.exceptions import MissingContextError

from rigor.config import RigorConfig
from rigor.io.store_lock import LockTimeoutError, local_lock

IMAGE_EXT = {".jpg", ".jpeg", ".png", ".tif", ".tiff", ".webp"}
VIDEO_EXT = {".mp4", ".mov", ".mkv", ".avi", ".m4v", ".webm", ".insv"}
STATE_FILE = ".processed.json"
STATE_FORMAT = "rigor.processed/1"


def _logger() -> logging.Logger | logging.LoggerAdapter:
    try:
        return get_run_logger()
    except MissingContextError:  # called as watch_drop_folder.fn(...) or from plain code
        return logging.getLogger(__name__)


def find_captures(fs: fsspec.AbstractFileSystem, root: str) -> list[dict[str, Any]]:
    """Captures directly below ``root``: ``{"name", "path", "source": folder | video}``, sorted by name."""
    found = []
    for entry in sorted(fs.ls(root, detail=True), key=lambda e: e["name"]):
        path, name = entry["name"], entry["name"].rstrip("/").rsplit("/", 1)[-1]
        if name.startswith((".", "_")):
            continue
        suffix = os.path.splitext(name)[1].lower()
        if entry["type"] == "file" and suffix in VIDEO_EXT:
            found.append({"name": os.path.splitext(name)[0], "path": path, "source": "video"})
        elif entry["type"] == "directory":
            names = [c["name"].rsplit("/", 1)[-1] for c in fs.ls(path, detail=True) if c["type"] == "file"]
            if "capture.json" in names or any(os.path.splitext(n)[1].lower() in IMAGE_EXT for n in names):
                found.append({"name": name, "path": path, "source": "folder"})
    return found


def _files(fs: fsspec.AbstractFileSystem, path: str) -> list[dict[str, Any]]:
    if fs.isfile(path):
        return [fs.info(path)]
    return [info for _, info in sorted(fs.find(path, detail=True).items())]


def fingerprint(fs: fsspec.AbstractFileSystem, path: str) -> tuple[str, float]:
    """(sha256 of the file listing with sizes and mtimes, newest mtime): cheap change detection."""
    h, newest = hashlib.sha256(), 0.0
    for info in _files(fs, path):
        mtime = info.get("mtime") or info.get("LastModified") or info.get("created") or 0
        mtime = mtime.timestamp() if hasattr(mtime, "timestamp") else float(mtime)
        newest = max(newest, mtime)
        h.update(f"{info['name'][len(path):]}|{info.get('size')}|{mtime}\n".encode())
    return h.hexdigest(), newest


def content_digest(fs: fsspec.AbstractFileSystem, path: str) -> str:
    """sha256 over every file's relative name and bytes (streamed): the capture's identity."""
    h = hashlib.sha256()
    for info in _files(fs, path):
        h.update(info["name"][len(path):].encode() + b"\0")
        with fs.open(info["name"], "rb") as f:
            while block := f.read(1 << 20):
                h.update(block)
    return h.hexdigest()


def load_state(out_root: Path) -> dict[str, Any]:
    """``.processed.json`` (an empty state when absent)."""
    path = out_root / STATE_FILE
    if not path.exists():
        return {"format": STATE_FORMAT, "captures": {}, "fingerprints": {}}
    return json.loads(path.read_text())


def save_state(out_root: Path, state: dict[str, Any]) -> None:
    tmp = out_root / f".{STATE_FILE}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(state, indent=1, sort_keys=True))
    os.replace(tmp, out_root / STATE_FILE)


def _local_copy(fs: fsspec.AbstractFileSystem, cap: dict, digest: str, out_root: Path) -> str:
    """A local path for the capture (remote drops are downloaded once into ``.drop-cache``)."""
    if isinstance(fs, LocalFileSystem):
        return cap["path"]
    dest = out_root / ".drop-cache" / digest[:16]
    if not dest.exists():
        fs.get(cap["path"], str(dest / cap["path"].rsplit("/", 1)[-1]), recursive=True)
    return str(dest / cap["path"].rsplit("/", 1)[-1])


def _process(cap: dict, digest: str, fs, out_root: Path, config: RigorConfig | None, store: str) -> str:
    from flows.reconstruct import reconstruct_sequence  # lazy: the drop flow imports nothing heavy

    out = out_root / f"{cap['name']}-{digest[:8]}"
    reconstruct_sequence(capture=_local_copy(fs, cap, digest, out_root), out=str(out), config=config,
                         store=store)
    return str(out)


@flow(name="watch-drop-folder")
def watch_drop_folder(drop: str, out_root: str, config: RigorConfig | None = None, store: str | None = None,
                      settle_s: float = 30.0) -> list[str]:
    """Reconstruct each new capture in ``drop`` once; return the output dirs finished in this scan."""
    log = _logger()
    root_dir = Path(out_root)
    root_dir.mkdir(parents=True, exist_ok=True)
    store = store or str(root_dir / "store")
    fs, root = fsspec.core.url_to_fs(drop)
    try:
        with local_lock(str(root_dir / ".watch.lock"), timeout_s=0):
            return _scan(fs, root, root_dir, config, store, settle_s, log)
    except LockTimeoutError:
        log.info("another scan of %s is running; skipping this one", drop)
        return []


def _scan(fs, root: str, out_root: Path, config, store: str, settle_s: float, log) -> list[str]:
    state, done = load_state(out_root), []
    for cap in find_captures(fs, root):
        sig, newest = fingerprint(fs, cap["path"])
        if time.time() - newest < settle_s:
            log.info("%s changed %.0f s ago; waiting for the copy to finish", cap["name"], time.time() - newest)
            continue
        known = state["fingerprints"].get(cap["path"], {})
        digest = known["digest"] if known.get("sig") == sig else content_digest(fs, cap["path"])
        state["fingerprints"][cap["path"]] = {"sig": sig, "digest": digest}
        entry = state["captures"].get(digest, {"attempts": 0})
        if entry.get("status") == "done":
            continue
        entry.update(name=cap["name"], source=cap["path"], kind=cap["source"], status="running",
                     updated=time.time())
        state["captures"][digest] = entry
        save_state(out_root, state)
        try:
            entry["out"] = _process(cap, digest, fs, out_root, config, store)
            entry.update(status="done", error=None)
            done.append(entry["out"])
            log.info("reconstructed %s -> %s", cap["name"], entry["out"])
        except Exception as exc:  # one bad capture must not stop the others; retried next scan
            entry.update(status="failed", error=f"{type(exc).__name__}: {exc}"[:1000])
            log.error("capture %s failed (retried on the next scan): %s", cap["name"], entry["error"])
        entry["attempts"] += 1
        entry["updated"] = time.time()
        save_state(out_root, state)
    return done
