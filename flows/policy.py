"""Prefect caching for rigor's stage units: the cache key is OUR unit key, never the run id.

A task that computes a stage unit takes its content key as an argument (``unit_key``, from
``rigor.io.store.make_key``), plus the store URL (``store``) and artifact kind (``kind``), and returns the
:class:`~rigor.io.store.ArtifactRef`. :class:`UnitKeyPolicy` keys the Prefect cache record on
``(task name, unit_key)`` only, so a new flow run of the same capture is ``Cached`` wherever the unit key
did not change. Before the cache lookup it checks that the referenced artifact still exists and verifies;
if not, it deletes the (now dangling) cache record, so the task body runs, ``compute_or_reuse`` rebuilds the
artifact and the new result is recorded under the same key. (Where Prefect's result storage is not a local
directory the record cannot be deleted; the policy then returns None: no caching for that call.)

``unit_cache_options(store)`` gives the task options that go with it: JSON result serializer (no pickles),
result records under ``<store>/prefect-results`` and, for local stores, SERIALIZABLE isolation with a
``FileSystemLockManager`` so that concurrent identical tasks compute once and the others read the result.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from prefect.cache_policies import CachePolicy
from prefect.context import TaskRunContext
from prefect.filesystems import LocalFileSystem
from prefect.locking.filesystem import FileSystemLockManager
from prefect.results import get_result_store
from prefect.utilities.hashing import hash_objects

from rigor.io.store import ArtifactStore

RESULTS_DIR = "prefect-results"
LOCKS_DIR = "prefect-locks"


@dataclass
class UnitKeyPolicy(CachePolicy):
    """Cache key = hash(task name, ``inputs[key_arg]``); None (no caching) when the artifact is gone/bad.

    Attributes:
        key_arg: task argument holding the unit's content key.
        store_arg: task argument holding the artifact store URL (optional on the task).
        kind_arg: task argument holding the artifact kind (optional on the task).
        verify: check every checksum of the referenced artifact (False: completion marker only).
    """

    key_arg: str = "unit_key"
    store_arg: str = "store"
    kind_arg: str = "kind"
    verify: bool = True

    def compute_key(self, task_ctx: TaskRunContext, inputs: dict[str, Any],
                    flow_parameters: dict[str, Any], **kwargs: Any) -> str | None:
        unit_key = inputs.get(self.key_arg)
        if not unit_key:
            return None
        cache_key = hash_objects({"task": task_ctx.task.name, "unit_key": unit_key}, raise_on_failure=True)
        store, kind = inputs.get(self.store_arg), inputs.get(self.kind_arg)
        if store and kind:
            artifacts = store if isinstance(store, ArtifactStore) else ArtifactStore(str(store))
            if not artifacts.is_valid(str(kind), str(unit_key), full=self.verify):
                # A cache hit would hand back a dangling ref: forget the record, so the task runs,
                # recomputes the artifact and records the new result under the same key.
                return cache_key if forget_record(cache_key) else None
        return cache_key


def forget_record(cache_key: str) -> bool:
    """Delete the current task's Prefect cache record ``cache_key``; False where storage is not local."""
    result_store = get_result_store()
    storage = result_store.metadata_storage or result_store.result_storage
    if not isinstance(storage, LocalFileSystem):
        return False
    path = Path(storage._resolve_path(cache_key))
    path.unlink(missing_ok=True)
    for k in (cache_key, str(path)):
        result_store.cache.pop(k, None)
    return True


def unit_cache_options(store: str, *, verify: bool = True, lock: bool = True) -> dict[str, Any]:
    """Options for ``task.with_options(**...)`` that cache a stage-unit task by its unit key.

    Args:
        store: artifact store URL (local directory or fsspec URL).
        verify: see :class:`UnitKeyPolicy`.
        lock: SERIALIZABLE isolation + file locks (local stores only; remote stores rely on
            ``ArtifactStore.lock`` inside the task, and Prefect's records stay in its default storage).
    """
    policy: CachePolicy = UnitKeyPolicy(verify=verify)
    options: dict[str, Any] = {"persist_result": True, "result_serializer": "json"}
    local = ArtifactStore(store).fs.local_path()
    if local is not None:
        options["result_storage"] = result_storage_path(local)
        if lock:
            policy = policy.configure(isolation_level="SERIALIZABLE",
                                      lock_manager=FileSystemLockManager(lock_files_directory=local / LOCKS_DIR))
    options["cache_policy"] = policy
    return options


def result_storage_path(store_dir: str | Path) -> Path:
    """``<store>/prefect-results``: where Prefect keeps its (tiny, JSON) cache records."""
    path = Path(store_dir) / RESULTS_DIR
    path.mkdir(parents=True, exist_ok=True)
    return path


def with_unit_cache(task: Any, store: str, **kwargs: Any) -> Any:
    """``task.with_options(**unit_cache_options(store, **kwargs))``."""
    return task.with_options(**unit_cache_options(store, **kwargs))
