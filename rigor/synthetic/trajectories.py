"""Walks for synthetic captures: gravity-aligned panorama poses ``T_world_pano`` (N, 4, 4) and times (N,).

Orientation comes from :func:`rigor.geometry.views.pano_rotation_from_heading` (panorama z axis = heading
in the horizontal plane, y = down), with the heading taken from the direction of motion and smoothed
(Gaussian over unwrapped angles, sigma in panoramas).

* :func:`loop_walk`: the loop world's ring, walked counter-clockwise once in ~0.75 N panoramas, continued
  past the start for ~0.125 N (same-heading revisit), then back for the rest (opposite-heading revisit).
  Every revisit of a place is at least ~0.75 N panoramas after its first visit (> 80 for N >= 120).
* :func:`tum_walk`: a given TUM trajectory (e.g. the Hilti ground truth) resampled by timestamp.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter1d

from rigor.errors import CaptureError
from rigor.geometry.poses import pose_from_rt
from rigor.geometry.views import pano_rotation_from_heading
from rigor.io.tum import read_tum
from rigor.synthetic.loopworld import WALK_SPEED_MPS, ring_polyline

LOOP_CAMERA_HEIGHT_M = 1.6
TUM_SKIP_S = 5.0  # the challenge ignores the first 5 s of each GT trajectory


@dataclass(frozen=True)
class Walk:
    """timestamps_s (N,) float64; T_world_pano (N, 4, 4) float64."""

    timestamps_s: np.ndarray
    T_world_pano: np.ndarray

    def __len__(self) -> int:
        return len(self.timestamps_s)


def poses_from_positions(positions: np.ndarray, headings_rad: np.ndarray, sigma: float = 1.0) -> np.ndarray:
    """(N, 3) positions and raw headings (N,) -> smoothed gravity-aligned ``T_world_pano`` (N, 4, 4)."""
    h = np.unwrap(np.asarray(headings_rad, dtype=np.float64))
    if sigma > 0 and len(h) > 1:
        h = gaussian_filter1d(h, sigma, mode="nearest")
    R = np.stack([pano_rotation_from_heading(a) for a in h])
    return pose_from_rt(R, positions)


def loop_schedule(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Walk phases of N panoramas: arc position in steps (N,), direction +1/-1 (N,), phase 0/1/2 (N,)."""
    n_a = int(round(0.75 * n))
    n_b = int(round(0.125 * n))
    k = np.arange(n, dtype=np.float64)
    apex = n_a + n_b - 1
    steps = np.where(k <= apex, k, apex - (k - apex) + 0.5)
    direction = np.where(k <= apex, 1.0, -1.0)
    phase = np.where(k < n_a, 0, np.where(k <= apex, 1, 2))
    return steps, direction, phase


def loop_walk(params: dict, n_panoramas: int, rate_hz: float, seed: int = 0, t0_s: float = 0.0) -> Walk:
    """The loop world's walk with revisits (see module docstring); ``params`` from ``loop_world_params``."""
    if n_panoramas < 2:
        raise CaptureError(f"a walk needs at least 2 panoramas, got {n_panoramas}")
    pts, s = ring_polyline(params)
    length = s[-1]
    n_a = int(round(0.75 * n_panoramas))
    step = length / n_a
    if step * rate_hz > 1.35 * WALK_SPEED_MPS:  # ring bigger than the walk (small N): keep walking speed
        step = WALK_SPEED_MPS / rate_hz
    steps, direction, phase = loop_schedule(n_panoramas)
    arc = np.mod(steps * step, length)
    xy = np.stack([np.interp(arc, s, pts[:, 0]), np.interp(arc, s, pts[:, 1])], axis=1)
    j = np.clip(np.searchsorted(s, arc), 1, len(s) - 1)
    tangent = pts[j] - pts[j - 1]
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    left = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    # revisits walk a different lane of the corridor; a slow seeded sway makes every pass unique
    rng = np.random.default_rng([seed, 3])
    lane = gaussian_filter1d(np.array([0.0, -0.3, 0.3])[phase], 2.0, mode="nearest")
    sway = 0.06 * np.sin(2 * np.pi * (np.arange(n_panoramas) / 23.0 + rng.uniform()))
    xy = xy + (lane + sway)[:, None] * left
    heading = np.arctan2(tangent[:, 1], tangent[:, 0]) + np.where(direction < 0, np.pi, 0.0)
    pos = np.c_[xy, np.full(n_panoramas, LOOP_CAMERA_HEIGHT_M)]
    times = t0_s + np.arange(n_panoramas) / rate_hz
    return Walk(times, poses_from_positions(pos, heading))


def tum_walk(path: str | Path, rate_hz: float, n_panoramas: int | None = None,
             skip_s: float = TUM_SKIP_S) -> Walk:
    """Resample a TUM trajectory to ``rate_hz`` by timestamp (from first + ``skip_s``), positions linearly
    interpolated, heading from the direction of motion over +-0.5 s (held while standing still), camera
    height = the trajectory's z. Timestamps keep the file's time base."""
    traj = read_tum(path)
    t, p = traj.timestamps_s, traj.positions
    start = t[0] + skip_s
    count = int(np.floor((t[-1] - start) * rate_hz)) + 1
    if count < 2:
        raise CaptureError(f"{path}: trajectory too short for {rate_hz} Hz after skipping {skip_s} s")
    if n_panoramas is not None:
        count = min(count, int(n_panoramas))
    ts = start + np.arange(count) / rate_hz
    pos = np.stack([np.interp(ts, t, p[:, i]) for i in range(3)], axis=1)
    ahead = np.stack([np.interp(np.minimum(ts + 0.5, t[-1]), t, p[:, i]) for i in range(2)], axis=1)
    behind = np.stack([np.interp(np.maximum(ts - 0.5, t[0]), t, p[:, i]) for i in range(2)], axis=1)
    vel = ahead - behind
    moving = np.linalg.norm(vel, axis=1) > 0.05
    heading = np.arctan2(vel[:, 1], vel[:, 0])
    if not moving.any():
        heading[:] = 0.0
    else:
        idx = np.where(moving, np.arange(count), 0)
        np.maximum.accumulate(idx, out=idx)
        idx[: np.argmax(moving)] = np.argmax(moving)
        heading = heading[idx]
    return Walk(ts, poses_from_positions(pos, heading))


def tum_frame_times(path: str | Path, walk: Walk, rate_hz: float) -> np.ndarray | None:
    """The TUM file's own timestamps (s) that fall within half a panorama interval of ``walk``'s span, when
    the file is denser than ``rate_hz`` (e.g. 30 Hz camera frames under a 3 Hz walk); else None."""
    t = read_tum(path).timestamps_s
    if len(t) < 2 or np.median(np.diff(t)) >= 1.0 / rate_hz:
        return None
    half = 0.5 / rate_hz
    keep = (t >= walk.timestamps_s[0] - half) & (t <= walk.timestamps_s[-1] + half)
    return t[keep].copy()
