"""TUM trajectory files: ``timestamp tx ty tz qx qy qz qw`` per line, ``#`` comments.

Poses are camera-to-world (``T_world_cam``); quaternions Hamilton, w last.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rigor.errors import CaptureError
from rigor.geometry.poses import pose_from_rt
from rigor.geometry.so3 import matrix_from_quat_xyzw, quat_xyzw_from_matrix


@dataclass(frozen=True)
class Trajectory:
    """Timestamps (N,) float64 and poses ``T_world_cam`` (N, 4, 4) float64."""

    timestamps_s: np.ndarray
    poses: np.ndarray

    @property
    def positions(self) -> np.ndarray:
        return self.poses[:, :3, 3]

    def __len__(self) -> int:
        return len(self.timestamps_s)


def read_tum(path: str | Path) -> Trajectory:
    """Read a TUM file; raise :class:`CaptureError` on malformed rows or non-increasing time."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise CaptureError(f"{path}: cannot read trajectory ({exc.strerror})") from exc
    rows = []
    for n, line in enumerate(lines, 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.replace(",", " ").split()
        if len(parts) != 8:
            raise CaptureError(f"{path}:{n}: expected 8 columns (t tx ty tz qx qy qz qw), got {len(parts)}")
        try:
            rows.append([float(p) for p in parts])
        except ValueError as exc:
            raise CaptureError(f"{path}:{n}: not a number ({exc})") from exc
    if not rows:
        raise CaptureError(f"{path}: trajectory has no poses")
    a = np.asarray(rows, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise CaptureError(f"{path}: trajectory has non-finite values")
    if np.any(np.diff(a[:, 0]) <= 0):
        raise CaptureError(f"{path}: timestamps are not strictly increasing")
    return Trajectory(a[:, 0].copy(), pose_from_rt(matrix_from_quat_xyzw(a[:, 4:8]), a[:, 1:4]))


def write_tum(path: str | Path, traj: Trajectory, header: str = "timestamp tx ty tz qx qy qz qw") -> None:
    """Write a TUM file (full float64 precision, atomic replace)."""
    path = Path(path)
    q = quat_xyzw_from_matrix(traj.poses[:, :3, :3])
    t = traj.poses[:, :3, 3]
    lines = [f"# {header}"]
    for ts, ti, qi in zip(traj.timestamps_s, t, q):
        lines.append(" ".join([f"{ts:.9f}"] + [repr(float(x)) for x in ti] + [repr(float(x)) for x in qi]))
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(path)
