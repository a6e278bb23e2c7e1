"""A video's frames are decoded once, into the run's artifact store, never beside the video (issue 13, part 8);
tests/io/test_io_readers.py holds the sampling and the bad-video errors."""
from __future__ import annotations

import os

import rigor.io.video as video_mod
from rigor.io.video import frames_dir_in_store, open_video_in_store
from rigor.pipeline.prepare import open_run_capture
from tests.io.test_io_readers import _video


def test_decoded_once_into_the_store_and_reused(tmp_path, monkeypatch):
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    video = _video(inputs / "walk.avi", 6)
    calls = []
    real = video_mod.read_video
    monkeypatch.setattr(video_mod, "read_video", lambda *a, **k: calls.append(1) or real(*a, **k))
    store = tmp_path / "store"
    first = open_video_in_store(video, store, rate_hz=100.0)
    second = open_video_in_store(video, store, rate_hz=100.0)
    assert len(calls) == 1, "the second open must reuse the decoded frames"
    assert first == second and first.source == "video" and first.n_panoramas == 6
    assert first.root == str(frames_dir_in_store(store, video, 100.0))
    assert sorted(os.listdir(inputs)) == ["walk.avi"]  # nothing beside the user's video
    assert [p.name for p in (store / "video-frames").iterdir()] == [frames_dir_in_store(store, video, 100.0).name]
    assert first.digest() == second.digest()


def test_a_run_decodes_into_its_artifact_store(tmp_path):
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    video = _video(inputs / "walk.avi", 12)  # 10 fps: 4 panoramas at 3 Hz
    out = tmp_path / "run"
    cap = open_run_capture(video, out, str(out / "artifacts"))
    assert cap.root.startswith(str((out / "artifacts" / "video-frames").resolve()))
    assert all(cap.path_of(p).is_file() for p in cap.panoramas)
    assert sorted(os.listdir(inputs)) == ["walk.avi"]
