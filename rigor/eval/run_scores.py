"""The benchmark scores of a run directory (``rigor eval``): the SLAM score on ``reconstruction/frames.tum``
(else ``trajectory.tum``) and, with ``--localization``, the localization score on ``localization/frames_map.tum``
(else ``trajectory_map.tum``, written by ``rigor localize``); per-pose errors to ``eval/errors.csv``."""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

from rigor.eval.config import EvalError
from rigor.eval.scoring import BenchmarkScore, error_rows, score_trajectory
from rigor.io.tum import Trajectory, read_tum

SLAM_FILES = ("frames.tum", "trajectory.tum")
LOCALIZATION_FILES = ("frames_map.tum", "trajectory_map.tum")


@dataclass(frozen=True)
class RunScore:
    """A task's :class:`BenchmarkScore` and the run file it was computed on (relative to the run)."""

    score: BenchmarkScore
    source: str

    def to_json(self) -> dict:
        return {**self.score.to_json(), "source": self.source}


def first_present(folder: Path, names: tuple[str, ...]) -> Path | None:
    """The first of ``names`` that is a file in ``folder``, else None."""
    return next((folder / n for n in names if (folder / n).is_file()), None)


def slam_score(run_dir: Path, gt: Trajectory, ignore_before_s: float | None) -> RunScore:
    """SE(3)-aligned benchmark score of the run's per-frame poses (``frames.tum``, else ``trajectory.tum``)."""
    path = first_present(Path(run_dir) / "reconstruction", SLAM_FILES)
    if path is None:
        raise EvalError(f"{run_dir}/reconstruction: no frames.tum or trajectory.tum to score")
    est = read_tum(path)
    s = score_trajectory("slam", est.timestamps_s, est.positions, gt.timestamps_s, gt.positions, ignore_before_s)
    return RunScore(s, str(path.relative_to(run_dir)))


def localization_score(run_dir: Path, gt: Trajectory, ignore_before_s: float | None) -> RunScore:
    """Benchmark score of the run's poses in the floor-plan frame (no alignment, x and y)."""
    path = first_present(Path(run_dir) / "localization", LOCALIZATION_FILES)
    if path is None:
        raise EvalError(f"{run_dir}/localization: no frames_map.tum or trajectory_map.tum; run `rigor localize "
                        f"{run_dir} --floorplan PNG ...` first, or evaluate without --localization")
    est = read_tum(path)
    s = score_trajectory("localization", est.timestamps_s, est.positions, gt.timestamps_s, gt.positions,
                         ignore_before_s)
    return RunScore(s, str(path.relative_to(run_dir)))


def write_errors_csv(path: Path, *scores: RunScore) -> Path:
    """``errors.csv``: one row per eligible GT pose, a ``<task>_error_m`` column per score (metres; empty
    where no estimate row lies within 10 ms). Written atomically."""
    rows = error_rows(*(s.score for s in scores))
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["gt_timestamp_s"])
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)
    return path
