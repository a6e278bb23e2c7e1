"""The content-keyed artifact store: keys, atomic publish, verification, quarantine, locks."""
from __future__ import annotations

import multiprocessing as mp
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from rigor.errors import ArtifactError
from rigor.io.store import ArtifactRef, ArtifactStore, chunks_for, make_key
from rigor.io.store_layout import complete_keys, list_local, local_root
from rigor.io.store_lock import LockTimeoutError

REPO = Path(__file__).resolve().parents[2]


def _key(tag: str) -> str:
    return make_key("test", "1", {"tag": tag}, None, [])


def _arrays(seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"depth": rng.random((3, 8, 12), dtype=np.float32), "mask": rng.random((3, 8, 12)) > 0.5,
            "K": np.eye(3)[None].repeat(3, 0), "scalar": np.array(2.5), "empty": np.zeros((0, 3), np.uint8),
            "half": rng.random(5).astype(np.float16)}


@pytest.fixture(params=["local", "memory", "s3"])
def store(request, tmp_path) -> ArtifactStore:
    """The same tests on a local folder, fsspec's memory and S3 (a moto server, tests/s3_helpers.py)."""
    if request.param == "s3":
        return ArtifactStore(f"s3://{request.getfixturevalue('s3_bucket')}/store")
    url = str(tmp_path / "store") if request.param == "local" else f"memory://t-{uuid.uuid4().hex}"
    return ArtifactStore(url)


def test_make_key_is_canonical_and_sees_every_field():
    base = make_key("predict", "1", {"a": 1, "b": [1, 2]}, {"kind": "sim"}, ["k1", "k2"])
    assert base == make_key("predict", "1", {"b": [1, 2], "a": 1}, {"kind": "sim"}, ["k1", "k2"])
    variants = [make_key("align", "1", {"a": 1, "b": [1, 2]}, {"kind": "sim"}, ["k1", "k2"]),
                make_key("predict", "2", {"a": 1, "b": [1, 2]}, {"kind": "sim"}, ["k1", "k2"]),
                make_key("predict", "1", {"a": 2, "b": [1, 2]}, {"kind": "sim"}, ["k1", "k2"]),
                make_key("predict", "1", {"a": 1, "b": [1, 2]}, {"kind": "da3"}, ["k1", "k2"]),
                make_key("predict", "1", {"a": 1, "b": [1, 2]}, {"kind": "sim"}, ["k2", "k1"])]
    assert len({base, *variants}) == 6 and len(base) == 64
    with pytest.raises(ArtifactError):
        make_key("x", "1", {"v": float("nan")}, None, [])


def test_round_trip_keeps_dtypes_shapes_attrs(store):
    arrays = _arrays()
    ref = store.write("predict", _key("rt"), arrays, {"frame": "block", "n": 3}, {"n_views": 3})
    assert ref.summary["n_views"] == 3 and ref.summary["arrays"]["depth"]["shape"] == [3, 8, 12]
    assert ref.url.endswith(f"predict/{ref.key[:2]}/{ref.key}.zarr")
    assert ArtifactRef.model_validate_json(ref.model_dump_json()) == ref
    got, attrs = store.read(ref)
    assert attrs == {"frame": "block", "n": 3}
    for name, a in arrays.items():
        assert got[name].dtype == a.dtype and got[name].shape == a.shape and np.array_equal(got[name], a)
    assert store.get("predict", ref.key) == ref and store.exists("predict", ref.key)
    assert store.get("predict", _key("other")) is None


def test_write_is_idempotent_and_leaves_no_temporaries(tmp_path):
    store = ArtifactStore(str(tmp_path))
    key = _key("idem")
    ref1 = store.write("predict", key, _arrays(0), {"v": 1})
    marker = tmp_path / "predict" / key[:2] / f"{key}.zarr" / ".complete"
    before = marker.stat().st_mtime_ns
    ref2 = store.write("predict", key, _arrays(1), {"v": 2})  # same key: the first content stays
    assert ref2 == ref1 and marker.stat().st_mtime_ns == before
    assert store.read(ref1)[1] == {"v": 1}
    assert not [p for p in tmp_path.rglob("*") if ".tmp-" in p.name]


def _chunk_files(root: Path, key: str, name: str) -> list[Path]:
    return sorted((root / "predict" / key[:2] / f"{key}.zarr" / name / "c").rglob("*"))


@pytest.mark.parametrize("damage", ["truncate", "delete_chunk", "swap_chunk", "drop_marker"])
def test_damaged_artifact_is_quarantined_and_recomputed(tmp_path, damage):
    store = ArtifactStore(str(tmp_path))
    key = _key("bad")
    rng = np.random.default_rng(3)
    arrays = {"depth": rng.random((2, 300, 300), dtype=np.float32)}  # one chunk per leading index
    ref = store.write("predict", key, arrays, {})
    chunks = [p for p in _chunk_files(tmp_path, key, "depth") if p.is_file()]
    assert len(chunks) == 2
    if damage == "truncate":
        chunks[0].write_bytes(chunks[0].read_bytes()[:100])
    elif damage == "delete_chunk":
        chunks[1].unlink()  # zarr would silently read the fill value
    elif damage == "swap_chunk":
        chunks[0].write_bytes(chunks[1].read_bytes())  # decodes fine, wrong content
    else:
        (tmp_path / "predict" / key[:2] / f"{key}.zarr" / ".complete").unlink()
    if damage == "drop_marker":
        assert store.get("predict", key) is None  # half-written = not there
    else:
        with pytest.raises(ArtifactError):
            store.read(ref)
        assert store.get("predict", key) is None
        assert any((tmp_path / ".quarantine").iterdir())
    calls = []
    ref2, executed = store.compute_or_reuse("predict", key, lambda: (calls.append(1) or arrays, {}, None))
    assert executed and calls == [1] and np.array_equal(store.read(ref2)[0]["depth"], arrays["depth"])


def test_remote_store_without_marker_is_not_there():
    store = ArtifactStore(f"memory://t-{uuid.uuid4().hex}")
    key = _key("remote")
    ref = store.write("predict", key, {"x": np.arange(10)}, {})
    store.fs.remove(f"{store.fs.root}/predict/{key[:2]}/{key}.zarr/.complete")
    assert store.get("predict", key) is None
    store.write("predict", key, {"x": np.arange(5)}, {})  # the leftover is replaced, not merged
    assert store.read(ref)[0]["x"].shape == (5,)


def test_complete_keys_agrees_with_exists(store):
    """The batched lookup `rigor status` uses: complete zarr and JSON artifacts, not a group without its
    marker, not a missing key, nor one of another kind; keys sharing a folder prefix included."""
    keys = [_key(f"c{i}") for i in range(40)]
    for i, key in enumerate(keys[:12]):
        if i % 3 == 0:
            store.write_json("predict", key, {"i": i})
        else:
            store.write("predict", key, {"x": np.arange(i)}, {})
    store.write("align", keys[20], {"x": np.arange(3)}, {})
    half = keys[1]
    store.fs.remove(f"{store.fs.root}/predict/{half[:2]}/{half}.zarr/.complete")
    found = store.complete_keys("predict", keys)
    assert found == {k for k in keys if store.exists("predict", k)}
    assert found == set(keys[:12]) - {half}
    root = local_root(store.url)  # `rigor status` lists a local store without opening it (store_layout)
    assert (root is None) == (not store.fs.is_local)  # the same decision as StoreFS (fsspec)
    if root is not None:
        assert complete_keys(root, "predict", keys, list_local, os.path.exists) == found
    assert store.complete_keys("align", keys) == {keys[20]}
    assert store.complete_keys("nothing", keys) == set()
    with pytest.raises(ArtifactError, match="bad artifact id"):
        store.complete_keys("predict", ["not-hex"])


def test_compute_or_reuse_runs_once_then_reuses(store):
    calls = []

    def fn():
        calls.append(1)
        return {"z": np.ones((4, 2), np.float32)}, {"d": 2}, {"n": 4}

    ref1, ex1 = store.compute_or_reuse("describe", _key("cr"), fn)
    ref2, ex2 = store.compute_or_reuse("describe", _key("cr"), fn)
    assert (ex1, ex2) == (True, False) and ref1 == ref2 and len(calls) == 1


def test_concurrent_threads_compute_once(store):
    calls, refs = [], []

    def fn():
        calls.append(1)
        time.sleep(0.3)
        return {"z": np.zeros(3)}, {}, None

    threads = [threading.Thread(target=lambda: refs.append(store.compute_or_reuse("x", _key("th"), fn)))
               for _ in range(3)]
    [t.start() for t in threads]
    [t.join() for t in threads]
    assert len(calls) == 1 and sorted(ex for _, ex in refs) == [False, False, True]


def _worker(url: str, log: str) -> None:
    def fn():
        with open(log, "a") as f:
            f.write("run\n")
        time.sleep(0.4)
        return {"z": np.arange(4)}, {}, None
    ArtifactStore(url).compute_or_reuse("x", _key("proc"), fn)


def test_concurrent_processes_compute_once(tmp_path):
    log = tmp_path / "calls.txt"
    ctx = mp.get_context("fork")
    procs = [ctx.Process(target=_worker, args=(str(tmp_path / "s"), str(log))) for _ in range(2)]
    [p.start() for p in procs]
    [p.join(30) for p in procs]
    assert [p.exitcode for p in procs] == [0, 0] and log.read_text() == "run\n"


def test_lock_times_out_and_is_released_when_holder_dies(tmp_path):
    store = ArtifactStore(str(tmp_path))
    key = _key("lock")
    code = ("import sys,time; sys.path.insert(0, sys.argv[2]); from rigor.io.store import ArtifactStore\n"
            "with ArtifactStore(sys.argv[1]).lock(sys.argv[3]):\n print('held', flush=True); time.sleep(60)")
    holder = subprocess.Popen([sys.executable, "-c", code, str(tmp_path), str(REPO), key],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(LockTimeoutError):
            with store.lock(key, timeout_s=0.3):
                pass
        os.kill(holder.pid, signal.SIGKILL)  # no clean-up: the kernel drops the flock
        holder.wait(10)
        with store.lock(key, timeout_s=5):
            pass
    finally:
        holder.kill()
        holder.wait(10)


def test_lease_lock_excludes_and_expires():
    store = ArtifactStore(f"memory://t-{uuid.uuid4().hex}")
    with store.lock("abcd1234", timeout_s=1, ttl_s=30):
        with pytest.raises(LockTimeoutError):
            with store.lock("abcd1234", timeout_s=0.3, ttl_s=30):
                pass
    with store.lock("abcd1234", timeout_s=1):  # released on exit
        pass


def test_json_artifacts_round_trip_and_corruption(store):
    ref = store.write_json("retrieve", _key("js"), {"pairs": [[1, 90]], "score": 0.5}, {"n": 1})
    assert ref.format == "json" and store.get("retrieve", ref.key) == ref
    assert store.read_json(ref) == {"pairs": [[1, 90]], "score": 0.5}
    path = f"{store.fs.root}/retrieve/{ref.key[:2]}/{ref.key}.json"
    store.fs.write_text(path, store.fs.read_text(path).replace("0.5", "0.7"))
    with pytest.raises(ArtifactError):
        store.read_json(ref)
    assert store.get("retrieve", ref.key) is None
    ref2, executed = store.compute_or_reuse_json("retrieve", ref.key, lambda: {"score": 0.5})
    assert executed and store.read_json(ref2) == {"score": 0.5}


def test_rejects_objects_nan_attrs_and_bad_ids(store):
    with pytest.raises(ArtifactError, match="no pickles"):
        store.write("x", _key("o"), {"a": np.array(["s", None], dtype=object)}, {})
    with pytest.raises(ArtifactError, match="NaN"):
        store.write("x", _key("n"), {"a": np.zeros(2)}, {"v": float("nan")})
    with pytest.raises(ArtifactError):
        store.get("../etc", _key("p"))
    with pytest.raises(ArtifactError):
        store.get("x", "not-a-key")


def test_chunks_follow_the_leading_axis():
    assert chunks_for((32, 336, 504), 4) == (1, 336, 504)
    assert chunks_for((10, 3), 4) == (10, 3)
    assert chunks_for((0, 3), 1) == (1, 3)
    assert chunks_for((), 8) == ()
    assert chunks_for((2_000_000, 3), 4)[0] < 2_000_000
