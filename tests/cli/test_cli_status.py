"""`rigor status`: the run record as a table or JSON, units found in the store while still pending, and the
exit code of a failed or missing run."""
from __future__ import annotations

import json
import uuid

import numpy as np
import pytest

from rigor.cli import main
from rigor.cli.status import status_report
from rigor.errors import OutputDirError
from rigor.io.runlog import RunLog
from rigor.io.store import ArtifactStore, make_key


def _keys(n: int) -> list[str]:
    return [make_key("predict", "1", {"i": i}, None, []) for i in range(n)]


def test_status_table_json_and_store_lookup(tmp_path, capsys):
    store = ArtifactStore(str(tmp_path / "store"))
    keys = _keys(3)
    log = RunLog(tmp_path / "out", write_interval_s=0, capture="walk", store=store.url)  # each change shown
    log.set_pending([(f"predict/block-{i:04d}", k) for i, k in enumerate(keys)])
    with log.track("predict/block-0000", keys[0]):
        store.write("predict", keys[0], {"d": np.zeros(2)}, {})
    store.write("predict", keys[1], {"d": np.ones(2)}, {})  # done by another worker, not yet recorded
    report = status_report(str(tmp_path / "out"))
    assert [u.get("in_store") for u in report["units"]] == [None, True, False]
    assert report["totals"]["executed"] == 1 and report["totals"]["pending"] == 2
    assert report["totals"]["in_store"] == 1

    assert main(["status", str(tmp_path / "out")]) == 0
    text = capsys.readouterr().out
    assert "predict/block-0001" in text and "pending (in store)" in text and keys[0][:12] in text
    assert "executed 1, reused 0, running 0, pending 2 (1 in store), failed 0" in text

    assert main(["status", str(tmp_path / "out"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["totals"] == report["totals"] and len(doc["units"]) == 3


def test_status_of_a_failed_run_exits_nonzero(tmp_path, capsys):
    log = RunLog(tmp_path)
    log.start_unit("graph", "cd" * 32)
    log.finish_unit("graph", "failed", error="ValueError: bad")
    log.finish_run("failed", "graph failed")
    assert main(["status", str(tmp_path)]) == 1
    assert "error: graph failed" in capsys.readouterr().out
    assert main(["status", str(tmp_path / "nope")]) == 2


def test_status_looks_up_a_store_that_is_not_local(tmp_path):
    """A store URL other than a local folder is opened as an ArtifactStore (fsspec), as before."""
    store = ArtifactStore(f"memory://status-{uuid.uuid4().hex}")
    keys = _keys(2)
    log = RunLog(tmp_path / "out", write_interval_s=0, store=store.url)
    log.set_pending([(f"predict/block-{i:04d}", k) for i, k in enumerate(keys)])
    store.write("predict", keys[1], {"d": np.ones(2)}, {})
    report = status_report(str(tmp_path / "out"))
    assert [u.get("in_store") for u in report["units"]] == [False, True] and report["store"] == store.url


def test_a_bad_record_is_one_clear_error(tmp_path):
    (tmp_path / "run.json").write_text(json.dumps({"units": [{"name": "graph", "stage": "graph"}]}))
    with pytest.raises(OutputDirError, match="is not a valid run record .unit 0 lacks one of name, stage, key"):
        status_report(str(tmp_path))
    (tmp_path / "run.json").write_text("{")
    with pytest.raises(OutputDirError, match="is not a valid run record .JSONDecodeError"):
        status_report(str(tmp_path))


def test_status_of_a_long_run_imports_no_numpy_pydantic_fsspec_or_zarr(tmp_path):
    """`rigor status` is polled during long runs: its parser is built alone, run.json is read as plain JSON
    and a local store's pending units are looked up by folder listings, so none of the heavy packages (a
    third of a second of imports: bench/status.py) is imported, even with pending units in the store."""
    import subprocess
    import sys

    store = ArtifactStore(str(tmp_path / "store"))
    keys = _keys(3)
    log = RunLog(tmp_path / "out", write_interval_s=0, capture="walk", store=store.url)
    log.set_pending([(f"predict/block-{i:04d}", k) for i, k in enumerate(keys)])
    store.write("predict", keys[1], {"d": np.ones(2)}, {})
    heavy = ("numpy", "pydantic", "fsspec", "zarr", "rigor.config", "rigor.cli.run", "cv2")
    code = ("import sys; from rigor.cli import _command_of, main; "
            "assert _command_of(['-v', 'status', 'x']) == 'status' and _command_of(['--help']) is None; "
            f"rc = main(['status', {str(tmp_path / 'out')!r}]); "
            f"print(rc, sorted(m for m in {heavy!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "pending (in store)" in out and out.strip().splitlines()[-1] == "0 []"
