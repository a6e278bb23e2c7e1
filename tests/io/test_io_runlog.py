"""run.json (RunLog): units recorded and reloaded, atomic writes under concurrent readers, clear load errors."""
from __future__ import annotations

import json
import threading

import pytest

from rigor.errors import OutputDirError
from rigor.io import runlog
from rigor.io.runlog import RunLog, installed_versions
from rigor.io.store import make_key


def _keys(n: int) -> list[str]:
    return [make_key("predict", "1", {"i": i}, None, []) for i in range(n)]


def test_runlog_records_units_and_reloads(tmp_path):
    keys = _keys(3)
    log = RunLog(tmp_path, capture="cap", input_digest="d" * 64, config={"a": 1},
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
    log = RunLog(tmp_path)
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


def test_load_errors_are_clear(tmp_path):
    with pytest.raises(OutputDirError, match="rigor run directory"):
        runlog.load(tmp_path)
    (tmp_path / "run.json").write_text("{not json")
    with pytest.raises(OutputDirError, match="not a valid run record"):
        runlog.load(tmp_path)
