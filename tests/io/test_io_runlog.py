"""run.json (RunLog): units recorded and reloaded, atomic writes under concurrent readers, clear load errors."""
from __future__ import annotations

import json
import threading
import time

import pytest

from rigor.errors import OutputDirError
from rigor.io import runlog
from rigor.io.runlog import RunLog, installed_versions
from rigor.io.store import make_key


def _keys(n: int) -> list[str]:
    return [make_key("predict", "1", {"i": i}, None, []) for i in range(n)]


def test_runlog_records_units_and_reloads(tmp_path):
    keys = _keys(3)
    log = RunLog(tmp_path, write_interval_s=0, capture="cap", input_digest="d" * 64, config={"a": 1},
                 versions=installed_versions(), backends={"predictor": {"kind": "simulated"}})
    log.set_pending([(f"predict/block-{i:04d}", k) for i, k in enumerate(keys)] + [("graph", keys[0], "graph")])
    rec = runlog.load(tmp_path)
    assert [u.status for u in rec.units] == ["pending"] * 4 and rec.units[0].stage == "predict"
    assert rec.versions["python"] and "numpy" in rec.versions
    with log.track("predict/block-0000", keys[0]) as unit:
        unit.executed = True
    with log.track("predict/block-0001", keys[1]) as unit:
        unit.executed = False
    with pytest.raises(RuntimeError):
        with log.track("predict/block-0002", keys[2]):
            raise RuntimeError("boom")
    rec = runlog.load(tmp_path / "run.json")
    assert [u.status for u in rec.units] == ["executed", "reused", "failed", "pending"]
    assert rec.units[2].error == "RuntimeError: boom" and rec.units[0].seconds >= 0
    assert rec.units[0].started <= rec.units[0].finished
    assert rec.totals() == {"executed": 1, "reused": 1, "running": 0, "pending": 1, "failed": 1}
    log.set_pending([("predict/block-0002", keys[2])])  # a retry plans the failed unit again
    assert runlog.load(tmp_path).units[2].status == "pending"
    log.finish_run("completed")
    assert runlog.load(tmp_path).status == "completed"
    assert not list(tmp_path.glob(".*.tmp"))


def test_readers_never_see_a_partial_file_while_threads_write(tmp_path):
    log = RunLog(tmp_path, write_interval_s=0)  # every change written: as many writes as possible
    stop, errors = threading.Event(), []

    def reader():
        while not stop.is_set():
            try:
                json.loads((tmp_path / "run.json").read_text())
            except ValueError as exc:  # a torn write would show here
                errors.append(exc)

    def writer(t):
        for i in range(40):
            log.start_unit(f"w{t}/{i}", "ab" * 32)
            log.finish_unit(f"w{t}/{i}", "executed")

    threads = [threading.Thread(target=reader)] + [threading.Thread(target=writer, args=(t,)) for t in range(2)]
    [t.start() for t in threads]
    [t.join() for t in threads[1:]]
    stop.set()
    threads[0].join()
    assert errors == [] and len(runlog.load(tmp_path).units) == 80


def test_progress_writes_are_throttled_and_the_last_change_lands(tmp_path, monkeypatch):
    writes = []
    real_replace = runlog.os.replace
    monkeypatch.setattr(runlog.os, "replace", lambda a, b: (writes.append(b), real_replace(a, b)))
    log = RunLog(tmp_path, write_interval_s=0.3)
    keys = _keys(1) * 300
    t0 = time.monotonic()
    log.set_pending([(f"render/chunk-{i:04d}", k) for i, k in enumerate(keys)])
    for i in range(300):
        log.start_unit(f"render/chunk-{i:04d}", keys[i])
        log.finish_unit(f"render/chunk-{i:04d}", "executed")
    assert len(writes) <= 2 + (time.monotonic() - t0) / 0.3      # 601 changes: one write per interval at most
    deadline = time.monotonic() + 5
    while runlog.load(tmp_path).totals()["executed"] < 300 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert runlog.load(tmp_path).totals()["executed"] == 300     # the timer wrote the last change
    n = len(writes)
    log.start_unit("predict/block-0000", keys[0])
    log.finish_unit("predict/block-0000", "failed", error="boom")  # a failure is written at once
    assert len(writes) > n and runlog.load(tmp_path).totals()["failed"] == 1
    log.start_unit("graph", keys[0])
    log.finish_run("completed")                                  # so is the end of the run
    rec = runlog.load(tmp_path)
    assert rec.status == "completed" and rec.units[-1].status == "running"


def test_the_file_is_pydantics_own_dump_of_the_record_after_every_kind_of_change(tmp_path):
    """Each unit's line is cached (serialised again only when it changed): after every change the file must
    still say what the record's own model_dump says, one unit per line."""
    keys = _keys(4)
    log = RunLog(tmp_path, write_interval_s=0, capture="cap", config={"a": {"b": [1, 2]}})

    def same() -> None:
        text = (tmp_path / "run.json").read_text()
        assert json.loads(text) == log.record.model_dump(mode="json")
        lines = text.splitlines()
        units = lines[lines.index(' "units": [') + 1:-2] if log.record.units else []
        assert [json.loads(u.rstrip(",")) for u in units] == [u.model_dump(mode="json") for u in log.record.units]

    same()
    log.set_pending([(f"predict/block-{i:04d}", k) for i, k in enumerate(keys[:3])])
    same()
    log.start_unit("predict/block-0000", keys[0])
    same()
    log.finish_unit("predict/block-0000", "executed")
    same()
    log.start_unit("predict/block-0001", keys[1])
    log.finish_unit("predict/block-0001", "failed", error="boom")
    same()
    log.set_pending([("predict/block-0001", keys[3]), ("graph", keys[0], "graph")])  # new key, back to pending
    same()
    log.start_unit("predict/block-0002", keys[2])
    log.set_backends({"predictor": {"kind": "simulated"}})
    same()
    log.finish_run("failed", "stopped")
    same()
    assert runlog.load(tmp_path).units[1].key == keys[3]


def test_a_large_record_is_written_at_most_at_the_byte_rate(tmp_path, monkeypatch):
    monkeypatch.setattr(runlog, "WRITE_BYTES_PER_S", 20_000)  # the record below is ~50 kB: one write per ~2.5 s
    writes = []
    real_replace = runlog.os.replace
    monkeypatch.setattr(runlog.os, "replace", lambda a, b: (writes.append(time.monotonic()), real_replace(a, b)))
    log = RunLog(tmp_path, write_interval_s=0.05)
    keys = _keys(1) * 200
    log.set_pending([(f"render/chunk-{i:04d}", k) for i, k in enumerate(keys)])
    time.sleep(0.2)  # the timer writes the planned units
    size = (tmp_path / "run.json").stat().st_size
    assert size > 40_000
    n, t0 = len(writes), time.monotonic()
    while time.monotonic() - t0 < 1.0:
        log.start_unit("render/chunk-0000", keys[0])
        log.finish_unit("render/chunk-0000", "executed")
        time.sleep(0.01)
    assert len(writes) - n <= 1  # at 0.05 s alone there would be ~20
    log.finish_run("completed")  # the end is written at once
    assert runlog.load(tmp_path).status == "completed"


def test_load_errors_are_clear(tmp_path):
    with pytest.raises(OutputDirError, match="rigor run directory"):
        runlog.load(tmp_path)
    (tmp_path / "run.json").write_text("{not json")
    with pytest.raises(OutputDirError, match="not a valid run record"):
        runlog.load(tmp_path)
