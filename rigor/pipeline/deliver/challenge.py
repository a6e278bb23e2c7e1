"""``rigor export --format challenge --name floor_X_YYYY-MM-DD_run_Z``: the Hilti-Trimble-Oxford benchmark's
submission file ``<name>.txt`` (TUM, one pose per camera frame), checked for coverage before it is written.

The source is the run's per-frame poses: ``localization/frames_map.tum`` when the run was localized in the
floor plan (the localization task's frame), else ``reconstruction/frames.tum`` (SLAM: any frame). A file
that would score 0 is refused: with a ground truth (``gt``), fewer than 99 % of its poses after
``ignore_before_s`` matched within 10 ms; without, fewer than 99 % of the capture's source frames have a row,
or the capture lists no frame timestamps at all (then a per-panorama file is all there is, ~10 % of 30 Hz).
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from rigor.eval.benchmark import MIN_COVERAGE
from rigor.eval.scoring import score_trajectory
from rigor.io.capture import Capture
from rigor.io.tum import Trajectory, read_tum, write_tum
from rigor.pipeline.deliver.run_data import ExportError

NAME_PATTERN = re.compile(r"floor_[A-Za-z0-9]+_\d{4}-\d{2}-\d{2}_run_\d+")


def check_name(name: str) -> str:
    """``name`` (without ``.txt``) if it is the benchmark's ``floor_X_YYYY-MM-DD_run_Z``, else ExportError."""
    stem = name[:-4] if name.endswith(".txt") else name
    if not NAME_PATTERN.fullmatch(stem):
        raise ExportError(f"--name {name!r}: the benchmark scores files named floor_X_YYYY-MM-DD_run_Z (e.g. "
                          "floor_1_2025-05-05_run_1), the sequence's own name; give that")
    return stem


def source_file(run_dir: Path) -> Path:
    """The per-frame pose file a submission is made from (see the module doc)."""
    for path in (run_dir / "localization" / "frames_map.tum", run_dir / "reconstruction" / "frames.tum"):
        if path.is_file():
            return path
    raise ExportError(f"{run_dir}: no reconstruction/frames.tum; rerun `rigor run` with this version (it writes "
                      "a pose for every frame)")


def check_coverage(est: Trajectory, capture: Capture | None, gt: Trajectory | None,
                   ignore_before_s: float | None) -> float:
    """The coverage the submission reaches (see the module doc); ExportError below 99 %."""
    if gt is not None:
        s = score_trajectory("slam", est.timestamps_s, est.positions, gt.timestamps_s, gt.positions,
                             ignore_before_s)
        cov, what = s.coverage_strict, "of the ground-truth poses have a row within 10 ms"
    elif capture is not None and capture.frame_timestamps_s is not None:
        frames = np.asarray(capture.frame_timestamps_s)
        if ignore_before_s is not None:
            frames = frames[frames >= ignore_before_s]
        cov = float(np.isin(np.round(frames, 6), np.round(est.timestamps_s, 6)).mean()) if len(frames) else 0.0
        what = "of the capture's frames have a row"
    else:
        raise ExportError("the capture lists no frame timestamps, so frames.tum has only the panoramas (~10 % of "
                          "a 30 Hz ground truth, a score of 0); give --gt-trajectory to check against the GT")
    if cov < MIN_COVERAGE:
        raise ExportError(f"only {100 * cov:.1f} % {what} (the benchmark needs 99 %); nothing written")
    return cov


def export_challenge(run_dir: Path, out: Path, name: str, capture: Capture | None, gt: Trajectory | None = None,
                     ignore_before_s: float | None = None) -> dict:
    """Write ``out/<name>.txt`` after :func:`check_name` and :func:`check_coverage`."""
    stem = check_name(name)
    src = source_file(Path(run_dir))
    est = read_tum(src)
    cov = check_coverage(est, capture, gt, ignore_before_s)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{stem}.txt"
    write_tum(path, est, header="timestamp tx ty tz qx qy qz qw")
    return {"file": str(path), "source": str(src), "rows": len(est), "coverage": cov}
