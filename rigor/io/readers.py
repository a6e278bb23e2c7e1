"""Capture readers: turn what a user points rigor at into one validated :class:`~rigor.io.capture.Capture`.

Sources, chosen by :func:`open_capture`:

- a folder with ``capture.json`` (written by ``rigor synth`` or a previous reader): loaded and checked;
- a folder of equirect images (``*.png``, ``*.jpg``, ``*.jpeg``, natural sort order); timestamps from
  ``timestamps.csv`` in the folder or ``timestamps_csv`` (columns ``file,timestamp_s``), else from the file
  names (:func:`timestamp_from_name`);
- a video file (``.mp4``, ``.avi``, ``.mkv``, ``.mov``): see :mod:`rigor.io.video`.

This is the only place that parses file names: later stages read indices and timestamps from the Capture.
Every problem is a one-line :class:`CaptureError` naming the file and what is wrong (docs/architecture.md §9).
"""
from __future__ import annotations

import csv
import json
import logging
import math
import os
import re
from pathlib import Path

from pydantic import ValidationError

from rigor.errors import CaptureError
from rigor.io.capture import CAPTURE_FORMAT, Capture, Panorama
from rigor.io.images import checked_image_size

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov")
TIMESTAMPS_CSV = "timestamps.csv"
MIN_PANORAMAS = 2
_FLOAT_RE = re.compile(r"(?<![\d.])\d+\.\d+(?![\d.])")
_DIGITS_RE = re.compile(r"\d+")
_NS_MIN_DIGITS = 10


def open_capture(path: str | os.PathLike, *, rate_hz: float = 3.0, frames_dir: str | os.PathLike | None = None,
                 timestamps_csv: str | os.PathLike | None = None) -> Capture:
    """Read a capture from a folder (with or without ``capture.json``) or a video file.

    ``rate_hz``: panorama rate sampled from a video; ``frames_dir``: where a video's frames are written as PNG
    (default: a temporary folder, never beside the video; ``rigor run`` decodes into its artifact store); ``timestamps_csv``: explicit timestamp table for a
    folder of images. Raises :class:`CaptureError` for anything unusable.
    """
    p = Path(path)
    if not p.exists():
        raise CaptureError(f"{p}: capture not found (give a folder of equirect images, a capture.json or a video)")
    if p.is_file() and p.name == "capture.json":
        p = p.parent
    if p.is_dir():
        if (p / "metadata.yaml").is_file() and not (p / "capture.json").is_file():
            raise CaptureError(f"{p}: a ROS 2 bag; stitch it first: `rigor run {p} --calib CALIB.yaml ...` or "
                               f"`rigor stitch {p} --calib CALIB.yaml --out CAPTURE_DIR`")
        if (p / "capture.json").is_file():
            if timestamps_csv is not None:
                log.warning("%s has a capture.json; ignoring timestamps_csv=%s", p, timestamps_csv)
            return load_capture_json(p)
        return read_image_folder(p, timestamps_csv=timestamps_csv)
    if p.suffix.lower() in VIDEO_SUFFIXES:
        from rigor.io.video import read_video

        return read_video(p, rate_hz=rate_hz, frames_dir=frames_dir)
    raise CaptureError(f"{p}: not a capture (expected a folder, a capture.json or a video with suffix "
                       f"{', '.join(VIDEO_SUFFIXES)})")


def has_ground_truth(path: str | os.PathLike) -> bool:
    """Whether the capture at ``path`` is synthetic (carries ground truth); a video never is, and is not
    decoded to find out."""
    p = Path(path)
    if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES:
        return False
    return open_capture(p).ground_truth is not None


def load_capture_json(folder: Path) -> Capture:
    """Load and check ``folder/capture.json``; ``root`` becomes ``folder`` (absolute)."""
    folder = Path(folder).resolve()
    path = folder / "capture.json"
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CaptureError(f"{path}: unreadable capture manifest ({exc})") from exc
    if not isinstance(doc, dict) or doc.get("format") != CAPTURE_FORMAT:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise CaptureError(f"{path}: format is {found!r}, expected {CAPTURE_FORMAT!r}")
    doc = {k: v for k, v in doc.items() if k not in ("format", "root")}
    try:
        capture = Capture.model_validate({**doc, "root": str(folder)})
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(x) for x in err["loc"])
        raise CaptureError(f"{path}: invalid capture manifest at {where}: {err['msg']}") from None
    for pos, pano in enumerate(capture.panoramas):
        if pano.index != pos:
            raise CaptureError(f"{path}: panorama {pos} has index {pano.index}; indices must be 0, 1, 2, ...")
    files = [capture.path_of(p) for p in capture.panoramas]
    size = validate_panoramas(path, files, [p.timestamp_s for p in capture.panoramas])
    if tuple(capture.equirect_size) != size:
        raise CaptureError(f"{path}: equirect_size {list(capture.equirect_size)} does not match the images "
                           f"({size[0]}x{size[1]}, e.g. {files[0]})")
    return capture


def read_image_folder(folder: Path, *, timestamps_csv: str | os.PathLike | None = None) -> Capture:
    """A folder of equirect images (natural file-name order) -> Capture with ``source='folder'``."""
    folder = Path(folder).resolve()
    files = sorted((f for f in folder.iterdir()
                    if f.is_file() and f.suffix.lower() in IMAGE_SUFFIXES and not f.name.startswith(".")),
                   key=lambda f: natural_key(f.name))
    if len(files) < MIN_PANORAMAS:
        validate_panoramas(folder, files, [])  # raises the empty / single-panorama error
    table = Path(timestamps_csv) if timestamps_csv is not None else folder / TIMESTAMPS_CSV
    if timestamps_csv is not None or table.is_file():
        stamps = timestamps_from_csv(table, [f.name for f in files])
    else:
        stamps = [_name_timestamp_or_fail(f) for f in files]
    size = validate_panoramas(folder, files, stamps)
    panos = tuple(Panorama(index=i, timestamp_s=t, file=f.name) for i, (f, t) in enumerate(zip(files, stamps)))
    log.info("capture %s: %d panoramas %dx%d, %.2f s", folder, len(panos), *size, stamps[-1] - stamps[0])
    return Capture(root=str(folder), source="folder", equirect_size=size, panoramas=panos)


def validate_panoramas(origin: Path, files: list[Path], stamps: list[float]) -> tuple[int, int]:
    """Check count, timestamps (finite, strictly increasing) and every image's header and end (2:1, one
    size, not truncated: :func:`~rigor.io.images.checked_image_size`), before any unit runs.

    Returns the common (width, height). ``origin`` names the capture in the count error.
    """
    if not files:
        raise CaptureError(f"{origin}: empty capture, no panoramas found (expected *.png/*.jpg/*.jpeg "
                           "equirect images, a capture.json or a video)")
    if len(files) < MIN_PANORAMAS:
        raise CaptureError(f"{origin}: only one panorama ({files[0].name}); a capture needs at least "
                           f"{MIN_PANORAMAS}")
    for i, (f, t) in enumerate(zip(files, stamps)):
        if not math.isfinite(t):
            raise CaptureError(f"{f}: timestamp is {t} (must be a finite number of seconds)")
        if i and t == stamps[i - 1]:
            raise CaptureError(f"{f}: duplicate timestamp {t!r} s (same as {files[i - 1].name})")
        if i and t < stamps[i - 1]:
            raise CaptureError(f"{f}: timestamp {t!r} s is earlier than {files[i - 1].name} ({stamps[i - 1]!r} s); "
                               "timestamps must increase in file order")
    first = checked_image_size(files[0])
    if first[0] != 2 * first[1]:
        raise CaptureError(f"{files[0]}: size {first[0]}x{first[1]} is not a 2:1 equirect "
                           "(width must be exactly 2 x height)")
    for f in files[1:]:
        size = checked_image_size(f)
        if size != first:
            raise CaptureError(f"{f}: size {size[0]}x{size[1]} differs from {files[0].name} "
                               f"({first[0]}x{first[1]}); all panoramas must have the same size")
    return first


def timestamps_from_csv(table: Path, names: list[str]) -> list[float]:
    """Timestamps (s) of ``names`` from a CSV with columns ``file,timestamp_s`` (file matched by name)."""
    try:
        with open(table, newline="") as f:
            rows = list(csv.DictReader(f))
            fields = set(rows[0].keys()) if rows else set()
    except OSError as exc:
        raise CaptureError(f"{table}: cannot read the timestamps table ({exc.strerror})") from exc
    if not {"file", "timestamp_s"} <= fields:
        raise CaptureError(f"{table}: needs a header with columns file,timestamp_s and one row per image")
    by_name: dict[str, float] = {}
    for line, row in enumerate(rows, start=2):
        name = Path((row["file"] or "").strip()).name
        try:
            t = float(row["timestamp_s"])
        except (TypeError, ValueError):
            raise CaptureError(f"{table}: line {line}: timestamp_s {row['timestamp_s']!r} is not a number") from None
        if name in by_name:
            raise CaptureError(f"{table}: line {line}: {name} is listed twice")
        by_name[name] = t
    missing = [n for n in names if n not in by_name]
    if missing:
        raise CaptureError(f"{table.parent / missing[0]}: missing timestamp ({len(missing)} image(s) have no "
                           f"row in {table.name})")
    return [by_name[n] for n in names]


def timestamp_from_name(name: str) -> float | None:
    """Seconds from a file name: the last decimal number (``10003.203206``), else the longest run of at
    least 10 digits read as nanoseconds (``..._10014014007000.jpg`` -> 10014.014007), else None."""
    stem = Path(name).stem
    floats = _FLOAT_RE.findall(stem)
    if floats:
        return float(floats[-1])
    runs = [r for r in _DIGITS_RE.findall(stem) if len(r) >= _NS_MIN_DIGITS]
    if not runs:
        return None
    ns = int(max(runs, key=len))
    return ns // 1_000_000_000 + (ns % 1_000_000_000) / 1e9


def natural_key(name: str) -> list:
    """Sort key that orders ``p2.png`` before ``p10.png``."""
    return [(0, int(tok), tok) if tok.isdigit() else (1, 0, tok.lower()) for tok in re.split(r"(\d+)", name)]


def _name_timestamp_or_fail(f: Path) -> float:
    t = timestamp_from_name(f.name)
    if t is None:
        raise CaptureError(f"{f}: missing timestamp (no seconds like 10003.203206 or >=10-digit nanoseconds "
                           f"in the name); add {TIMESTAMPS_CSV} with columns file,timestamp_s")
    return t
