"""Shared by the levelling tests: the angle between up vectors and the Hilti floor-1 GT walk with the
synthetic bag's hand (as rigor.synthetic.bag_writer makes it), its IMU sample times and its 3 Hz frames."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rigor.method.level import nearest_sample
from rigor.synthetic.handheld import HandheldMotion
from rigor.synthetic.trajectories import Walk, tum_walk

WALK = Path(__file__).resolve().parents[2] / "shared/data/hilti/groundtruth/floor_1_2025-05-05_run_1.txt"


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles (deg) between the rows of ``a`` and ``b`` (any lengths)."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1, 1)))


def handheld_walk(rate_hz: float, duration_s: float | None = None):
    """``(motion, t, idx, up)``: the floor-1 walk's first ``duration_s`` (None: all of it) with the hand of
    seed 0, IMU sample times ``t`` at ``rate_hz`` from 0.1 s, frames at 3 Hz from 1.1 s (the IMU's lead) as
    the samples ``idx`` nearest them, and their true up (IMU = cam0 frame). Skips without the shared data."""
    if not WALK.is_file():
        pytest.skip(f"Hilti ground truth not found at {WALK} (shared data of the project)")
    n = None if duration_s is None else int(np.ceil((duration_s + 0.5) * 3.0)) + 1
    walk = tum_walk(WALK, 3.0, n)
    motion = HandheldMotion(Walk(walk.timestamps_s - walk.timestamps_s[0], walk.T_world_pano), seed=0)
    span = motion.span_s[1]
    t_end, f_end = (span - 0.1, span - 0.2) if duration_s is None else (duration_s + 0.1, duration_s)
    t = np.arange(0.1, t_end, 1.0 / rate_hz)
    tf = np.arange(1.1, f_end, 1.0 / 3.0)
    up = motion.T_world_cam0(tf)[:, :3, :3].transpose(0, 2, 1) @ np.array([0.0, 0.0, 1.0])
    return motion, t, nearest_sample(t, tf), up
