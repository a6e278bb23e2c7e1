"""The drop-folder flow (run as plain code via .fn, with a stand-in for flows.reconstruct)."""
from __future__ import annotations

import json
import os
import sys
import time
import types
import uuid

import fsspec
import pytest

from flows.watch import find_captures, watch_drop_folder


@pytest.fixture
def fake_reconstruct(monkeypatch):
    calls, failing = [], set()

    def reconstruct_sequence(capture: str, out: str, config: dict | None = None, store: str | None = None):
        calls.append((os.path.basename(capture.rstrip("/")), out, store))
        if os.path.basename(capture) in failing:
            raise RuntimeError("predictor exploded")
        os.makedirs(out, exist_ok=True)
        return {"out": out}

    module = types.ModuleType("flows.reconstruct")
    module.reconstruct_sequence = reconstruct_sequence
    monkeypatch.setitem(sys.modules, "flows.reconstruct", module)
    return calls, failing


def _make_drop(root):
    (root / "cap_a").mkdir(parents=True)
    (root / "cap_a" / "capture.json").write_text('{"format": "rigor.capture/1"}')
    (root / "cap_b").mkdir()
    (root / "cap_b" / "000.jpg").write_bytes(b"\xff\xd8jpeg")
    (root / "walk.mp4").write_bytes(b"video")
    (root / ".partial").mkdir()
    (root / ".partial" / "capture.json").write_text("{}")
    (root / "notes.txt").write_text("not a capture")
    (root / "empty_dir").mkdir()
    old = time.time() - 3600
    for p in root.rglob("*"):
        os.utime(p, (old, old))


def test_find_captures_recognises_folders_and_videos(tmp_path):
    _make_drop(tmp_path)
    fs, root = fsspec.core.url_to_fs(str(tmp_path))
    found = {(c["name"], c["source"]) for c in find_captures(fs, root)}
    assert found == {("cap_a", "folder"), ("cap_b", "folder"), ("walk", "video")}


def test_scans_process_once_retry_failures_and_see_changes(tmp_path, fake_reconstruct):
    calls, failing = fake_reconstruct
    drop, out = tmp_path / "drop", tmp_path / "out"
    _make_drop(drop)
    failing.add("cap_b")
    done = watch_drop_folder.fn(str(drop), str(out), settle_s=60)
    assert sorted(c[0] for c in calls) == ["cap_a", "cap_b", "walk.mp4"] and len(done) == 2
    assert all(c[2] == str(out / "store") for c in calls)
    state = json.loads((out / ".processed.json").read_text())
    by_name = {e["name"]: e for e in state["captures"].values()}
    assert by_name["cap_b"]["status"] == "failed" and "predictor exploded" in by_name["cap_b"]["error"]
    assert by_name["cap_a"]["status"] == "done" and by_name["cap_a"]["out"].startswith(str(out / "cap_a-"))

    calls.clear()
    failing.clear()
    assert len(watch_drop_folder.fn(str(drop), str(out), settle_s=60)) == 1  # only the failed one again
    assert [c[0] for c in calls] == ["cap_b"]
    calls.clear()
    assert watch_drop_folder.fn(str(drop), str(out), settle_s=60) == [] and calls == []

    (drop / "cap_a" / "capture.json").write_text('{"format": "rigor.capture/1", "v": 2}')  # new content
    assert watch_drop_folder.fn(str(drop), str(out), settle_s=60) == []  # still being written: wait
    old = time.time() - 3600
    os.utime(drop / "cap_a" / "capture.json", (old, old))
    assert len(watch_drop_folder.fn(str(drop), str(out), settle_s=60)) == 1 and [c[0] for c in calls] == ["cap_a"]


def test_remote_drop_is_downloaded_once(tmp_path, fake_reconstruct):
    calls, _ = fake_reconstruct
    fs = fsspec.filesystem("memory")
    root = f"/drop-{uuid.uuid4().hex}"
    fs.pipe({f"{root}/site1/capture.json": b"{}", f"{root}/site1/panoramas/000.png": b"png"})
    out = tmp_path / "out"
    done = watch_drop_folder.fn(f"memory://{root}", str(out), store=str(tmp_path / "s"), settle_s=0)
    assert len(done) == 1 and calls[0][0] == "site1"
    local = out / ".drop-cache"
    assert (next(local.iterdir()) / "site1" / "panoramas" / "000.png").read_bytes() == b"png"
    assert watch_drop_folder.fn(f"memory://{root}", str(out), settle_s=0) == []
