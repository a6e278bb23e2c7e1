"""Video captures: sample equirect frames at a fixed rate by their stream timestamps and store them as PNG.

Frames are chosen on a time grid anchored at the first frame: the first frame whose stream timestamp
(``CAP_PROP_POS_MSEC``) reaches each grid point ``t_0 + k / rate_hz`` is kept, so a variable frame rate or
dropped frames do not shift the sampling. Timestamps are the stream's, in seconds from its start.
"""
from __future__ import annotations

import hashlib
import logging
import math
import os
import shutil
import tempfile
from pathlib import Path

import cv2

from rigor.errors import CaptureError, ConfigError
from rigor.io.capture import Capture, Panorama
from rigor.io.images import write_image

log = logging.getLogger(__name__)

_EPS_S = 1e-6  # tolerance of the grid comparison (stream timestamps are rounded to ms)


FRAMES_KIND = "video-frames"


def default_frames_dir(video: Path) -> Path:
    """A fresh temporary folder (never beside the video, whose folder may be read-only); ``rigor run`` decodes
    into the run's artifact store instead (:func:`open_video_in_store`)."""
    return Path(tempfile.mkdtemp(prefix=f"rigor-{video.stem}-frames-"))


def frames_dir_in_store(store_root: Path, video: Path, rate_hz: float) -> Path:
    """``STORE/video-frames/<sha256 of the video's bytes, 16 hex>-<rate>hz``: content-keyed, so one decode
    serves every run on that store."""
    h = hashlib.sha256()
    with open(video, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return Path(store_root) / FRAMES_KIND / f"{h.hexdigest()[:16]}-{float(rate_hz):g}hz"


def open_video_in_store(video: str | os.PathLike, store_root: Path, *, rate_hz: float = 3.0) -> Capture:
    """The capture of ``video`` with its frames in the artifact store at ``store_root``: decoded once (into a
    temporary sibling, renamed into place when complete, ``capture.json`` last), reused by later calls."""
    from rigor.io.readers import load_capture_json

    video = Path(video).resolve()
    final = frames_dir_in_store(store_root, video, rate_hz)
    if (final / "capture.json").is_file():
        log.info("video %s: reusing its decoded frames in %s", video, final)
        return load_capture_json(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.partial-", dir=final.parent))
    try:
        capture = read_video(video, rate_hz=rate_hz, frames_dir=tmp)
        capture.save(tmp / "capture.json")
        try:
            tmp.rename(final)
        except OSError:  # another run published the same decode first
            if not (final / "capture.json").is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return load_capture_json(final)


def read_video(video: str | os.PathLike, *, rate_hz: float = 3.0,
               frames_dir: str | os.PathLike | None = None) -> Capture:
    """Sample ``video`` at ``rate_hz``; frames go to ``frames_dir/frame_{k:06d}.png`` (k = frame number;
    default: :func:`default_frames_dir`).

    Returns a Capture with ``source='video'``, ``root = frames_dir``, ``Panorama.frame_index = k`` and every
    frame's stream timestamp in ``frame_timestamps_s``.
    Raises :class:`CaptureError` for an unreadable video, a non-2:1 frame size, non-increasing stream
    timestamps or fewer than two sampled frames.
    """
    video = Path(video).resolve()
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise ConfigError(f"rate_hz must be a positive number of panoramas per second, got {rate_hz!r}")
    out = Path(frames_dir).resolve() if frames_dir is not None else default_frames_dir(video)
    cap = cv2.VideoCapture(str(video))
    if not cap.isOpened():
        raise CaptureError(f"{video}: cannot open the video (unsupported codec or not a video file)")
    try:
        w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        if w != 2 * h or h <= 0:
            raise CaptureError(f"{video}: frame size {w}x{h} is not a 2:1 equirect (width must be exactly 2 x height)")
        panos, frame_times = _sample(cap, video, out, 1.0 / float(rate_hz), (w, h))
    finally:
        cap.release()
    if len(panos) < 2:
        what = "no frames" if not panos else "only one frame"
        raise CaptureError(f"{video}: {what} at {rate_hz} Hz; a capture needs at least 2 panoramas "
                           "(use a longer video or a higher rate_hz)")
    log.info("video %s: %d panoramas at %.2f Hz -> %s", video, len(panos), rate_hz, out)
    return Capture(root=str(out), source="video", video=str(video), equirect_size=(w, h), panoramas=tuple(panos),
                   frame_timestamps_s=tuple(frame_times))


def _sample(cap: cv2.VideoCapture, video: Path, out: Path, period_s: float,
            size: tuple[int, int]) -> tuple[list[Panorama], list[float]]:
    """The sampled panoramas and the stream timestamp of every frame (frames.tum has a row for each)."""
    panos: list[Panorama] = []
    frame_times: list[float] = []
    next_t: float | None = None
    prev_t = -math.inf
    k = -1
    while cap.grab():
        k += 1
        t = cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
        if not math.isfinite(t):
            raise CaptureError(f"{video}: frame {k} has no valid stream timestamp ({t})")
        if t <= prev_t:
            raise CaptureError(f"{video}: stream timestamps do not increase at frame {k} "
                               f"({t:.6f} s after {prev_t:.6f} s); re-mux the video or extract frames yourself")
        prev_t = t
        frame_times.append(t)
        if next_t is None:
            next_t = t
        if t + _EPS_S < next_t:
            continue
        while next_t <= t + _EPS_S:
            next_t += period_s
        ok, bgr = cap.retrieve()
        if not ok or bgr is None:
            raise CaptureError(f"{video}: frame {k} cannot be decoded (truncated or corrupt video)")
        if (bgr.shape[1], bgr.shape[0]) != size:
            raise CaptureError(f"{video}: frame {k} is {bgr.shape[1]}x{bgr.shape[0]}, header says {size[0]}x{size[1]}")
        name = f"frame_{k:06d}.png"
        write_image(out / name, bgr[..., ::-1] if bgr.ndim == 3 else bgr)
        panos.append(Panorama(index=len(panos), timestamp_s=t, file=name, frame_index=k))
    return panos, frame_times
