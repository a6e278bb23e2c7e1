"""Video captures: sampling by stream time, the bad-video errors, and the frames decoded once, into the run's
artifact store, never beside the video (issue 13, part 8)."""
from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

import rigor.io.video as video_mod
from rigor.io.video import frames_dir_in_store, open_video_in_store
from rigor.pipeline.prepare import open_run_capture
from rigor.errors import CaptureError
from rigor.io.readers import open_capture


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


def _video(path, n, fps=10.0, size=(32, 16), fourcc="MJPG"):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, size)
    assert w.isOpened(), f"cannot write {fourcc} here"
    for i in range(n):
        w.write(np.full((size[1], size[0], 3), (20 * i, 0, 255 - 20 * i), np.uint8))  # BGR
    w.release()
    return path


@pytest.mark.parametrize("ext,fourcc", [(".avi", "MJPG"), (".mp4", "mp4v")])
def test_video_sampled_by_stream_time(tmp_path, ext, fourcc):
    video = _video(tmp_path / f"walk{ext}", 12, fourcc=fourcc)
    cap = open_capture(video, rate_hz=3.0, frames_dir=tmp_path / "frames")
    assert cap.source == "video" and cap.video == str(video.resolve()) and cap.equirect_size == (32, 16)
    # 10 fps, grid 0, 1/3, 2/3, 1: first frames at or after each grid point
    assert [p.frame_index for p in cap.panoramas] == [0, 4, 7, 10]
    np.testing.assert_allclose(cap.timestamps(), [0.0, 0.4, 0.7, 1.0], atol=1e-6)
    np.testing.assert_allclose(cap.frame_timestamps_s, np.arange(12) / 10.0, atol=1e-6)  # every frame: frames.tum
    from rigor.io.images import read_image
    img = read_image(cap.path_of(cap.panoramas[1]))
    assert abs(int(img[0, 0, 2]) - 80) <= 8 and abs(int(img[0, 0, 0]) - 175) <= 8  # RGB of BGR (80, 0, 175)


def test_video_default_frames_dir_is_never_beside_the_video(tmp_path):
    video = _video(tmp_path / "walk.avi", 4)
    cap = open_capture(video, rate_hz=100.0)
    assert not Path(cap.root).is_relative_to(tmp_path) and sorted(tmp_path.iterdir()) == [video]
    assert [p.frame_index for p in cap.panoramas] == [0, 1, 2, 3]
    assert all(cap.path_of(p).is_file() for p in cap.panoramas)
    shutil.rmtree(cap.root)


def test_video_wrong_aspect(tmp_path):
    video = _video(tmp_path / "sq.avi", 4, size=(16, 16))
    with pytest.raises(CaptureError, match=r"sq.avi: frame size 16x16 is not a 2:1") as e:
        open_capture(video)
    assert "\n" not in str(e.value)


def test_video_single_frame(tmp_path):
    video = _video(tmp_path / "short.avi", 3)
    with pytest.raises(CaptureError, match=r"short.avi: only one frame at 1.0 Hz"):
        open_capture(video, rate_hz=1.0)


def test_video_garbage(tmp_path):
    (tmp_path / "bad.mp4").write_bytes(b"\x00" * 100)
    with pytest.raises(CaptureError, match="bad.mp4: cannot open the video"):
        open_capture(tmp_path / "bad.mp4")


def test_video_bad_rate(tmp_path):
    from rigor.errors import ConfigError
    video = _video(tmp_path / "walk.avi", 4)
    with pytest.raises(ConfigError):
        open_capture(video, rate_hz=math.nan)
