"""UnitKeyPolicy under a real (temporary) Prefect backend: reuse across flow runs, only dependents
recompute, lost or corrupted artifacts recompute, concurrent identical tasks compute once."""
from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from prefect import flow, task

from flows.policy import UnitKeyPolicy, unit_cache_options, with_unit_cache
from flows.settings import configure_prefect
from rigor.io.store import ArtifactRef, ArtifactStore, make_key

CALLS: list[str] = []


@task
def make_data(unit_key: str, store: str, kind: str, n: int) -> ArtifactRef:
    CALLS.append("make")
    fn = lambda: ({"x": np.arange(n, dtype=np.float64)}, {"n": n}, None)  # noqa: E731
    return ArtifactStore(store).compute_or_reuse(kind, unit_key, fn)[0]


@task
def scale(unit_key: str, store: str, kind: str, src: ArtifactRef, factor: float) -> ArtifactRef:
    CALLS.append("scale")
    s = ArtifactStore(store)
    return s.compute_or_reuse(kind, unit_key, lambda: ({"x": s.read(src)[0]["x"] * factor}, {}, None))[0]


@task
def total(unit_key: str, store: str, kind: str, src: ArtifactRef) -> ArtifactRef:
    CALLS.append("total")
    s = ArtifactStore(store)
    return s.compute_or_reuse_json(kind, unit_key, lambda: {"sum": float(s.read(src)[0]["x"].sum())})[0]


@flow
def tiny_pipeline(store: str, n: int, factor: float) -> dict:
    ka = make_key("make", "1", {"n": n}, None, [])
    kb = make_key("scale", "1", {"factor": factor}, None, [ka])
    kc = make_key("total", "1", {}, None, [kb])
    a = with_unit_cache(make_data, store)(unit_key=ka, store=store, kind="make", n=n, return_state=True)
    b = with_unit_cache(scale, store)(unit_key=kb, store=store, kind="scale", src=a.result(), factor=factor,
                                      return_state=True)
    c = with_unit_cache(total, store)(unit_key=kc, store=store, kind="total", src=b.result(), return_state=True)
    return {"states": [a.name, b.name, c.name], "total": ArtifactStore(store).read_json(c.result())["sum"],
            "refs": [a.result(), b.result(), c.result()]}


def _run(store: Path, n: int = 4, factor: float = 2.0) -> tuple[dict, list[str]]:
    CALLS.clear()
    out = tiny_pipeline(str(store), n, factor)
    return out, list(CALLS)


@pytest.mark.slow
def test_reuse_dependents_and_lost_artifacts(tmp_path, prefect_harness):
    out, calls = _run(tmp_path)
    assert out["states"] == ["Completed"] * 3 and calls == ["make", "scale", "total"] and out["total"] == 12.0
    out, calls = _run(tmp_path)
    assert out["states"] == ["Cached"] * 3 and calls == []
    out, calls = _run(tmp_path, factor=3.0)  # changed input: only dependents run
    assert out["states"] == ["Cached", "Completed", "Completed"] and calls == ["scale", "total"]
    assert out["total"] == 18.0

    ref_b = out["refs"][1]
    shutil.rmtree(ref_b.url)  # deleted artifact: Prefect's record would be dangling
    out, calls = _run(tmp_path, factor=3.0)
    assert out["states"] == ["Cached", "Completed", "Cached"] and calls == ["scale"]
    assert ArtifactStore(str(tmp_path)).is_valid("scale", ref_b.key)

    chunk = next(p for p in (Path(out["refs"][0].url) / "x" / "c").rglob("*") if p.is_file())
    chunk.write_bytes(chunk.read_bytes()[:5])  # corrupted artifact
    out, calls = _run(tmp_path, factor=3.0)
    assert out["states"] == ["Completed", "Cached", "Cached"] and calls == ["make"] and out["total"] == 18.0


@pytest.mark.slow
def test_results_are_small_json_records(tmp_path, prefect_harness):
    _run(tmp_path)
    records = [p for p in (tmp_path / "prefect-results").iterdir() if p.is_file()]
    assert len(records) == 3
    for rec in records:
        doc = json.loads(rec.read_text())
        assert doc["metadata"]["serializer"]["type"] == "json" and rec.stat().st_size < 3000
        assert "rigor.io.store.ArtifactRef" in rec.read_text() and "pickle" not in rec.read_text()


@task
def slow_unit(unit_key: str, store: str, kind: str) -> ArtifactRef:
    CALLS.append("slow")
    time.sleep(0.5)
    return ArtifactStore(store).write_json(kind, unit_key, {"ok": True})


@flow
def twice_at_once(store: str) -> list[str]:
    key = make_key("slow", "1", {}, None, [])
    t = with_unit_cache(slow_unit, store)
    futures = [t.submit(unit_key=key, store=store, kind="slow") for _ in range(2)]
    [f.wait() for f in futures]
    return [f.state.name for f in futures]


@pytest.mark.slow
def test_concurrent_identical_tasks_compute_once(tmp_path, prefect_harness):
    CALLS.clear()
    states = twice_at_once(str(tmp_path))
    assert CALLS == ["slow"] and sorted(states) == ["Cached", "Completed"]


def test_options_and_policy_without_a_server(tmp_path):
    opts = unit_cache_options(str(tmp_path))
    assert opts["result_serializer"] == "json" and opts["result_storage"] == tmp_path.resolve() / "prefect-results"
    assert opts["cache_policy"].isolation_level == "SERIALIZABLE" and opts["cache_policy"].lock_manager
    remote = unit_cache_options("memory://policy-test")
    assert "result_storage" not in remote and remote["cache_policy"].lock_manager is None
    assert isinstance(remote["cache_policy"], UnitKeyPolicy)


def test_configure_prefect_sets_embedded_defaults(tmp_path, monkeypatch):
    for name in ("PREFECT_API_URL", "PREFECT_LOGGING_EXTRA_LOGGERS", "PREFECT_SERVER_ANALYTICS_ENABLED"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("PREFECT_HOME", os.environ["PREFECT_HOME"])  # restored after the test
    env = configure_prefect(tmp_path / "home")
    assert env["mode"] == "embedded" and env["PREFECT_HOME"] == str((tmp_path / "home").resolve())
    assert env["PREFECT_SERVER_ANALYTICS_ENABLED"] == "false" and env["DO_NOT_TRACK"] == "1"
    assert env["PREFECT_LOGGING_EXTRA_LOGGERS"] == "rigor" and (tmp_path / "home").is_dir()
    monkeypatch.setenv("PREFECT_API_URL", "http://127.0.0.1:4200/api")
    assert configure_prefect(tmp_path / "home")["mode"] == "server"
