"""How a tour is walked: its route smoothed and swayed, timed at the pace of the Hilti GT walks, sampled.

Measured on the two GT walks (``tum_walk`` at 3 Hz, heading from the motion over +-0.5 s), floor 1 / floor 2:
median speed 1.32 / 1.10 m/s, 95th percentile 1.50 / 1.29, max 1.60 / 1.43 m/s; yaw rate median 9.6 / 9.5
deg/s, 95th percentile 45 / 42, 99th 97 / 82, max 185 / 167 deg/s; |acceleration| 95th percentile 0.70 /
0.78 m/s^2; camera height wobble (minus a 2 s average) 2.2 / 1.8 cm std. Hence:

* **smooth**: the route polyline, resampled every ``STEP_M``, is Gaussian-smoothed (sigma ``SMOOTH_SIGMA_M``)
  and swayed sideways (``SWAY_M``, period ``SWAY_PERIOD_M``, as ``loop_walk``); wherever a sample would come
  closer than the clearance to a wall, the unsmoothed polyline (which keeps it) is blended back in;
* **time**: speed v0 (drawn between the GT medians) with a slow wobble (``SPEED_WOBBLE``), the turn rate
  bounded by ``YAW_RATE_MAX_DEG_S`` (a reversal at a dead end is a standing turn that takes its time),
  |acceleration| by ``ACCEL_MAX_MPS2``; heading = direction of motion;
* **sample** at the capture rate until the length is walked; camera height with a ``BOB_M`` bob (<= 2.5 x).
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import binary_dilation, gaussian_filter1d

from rigor.synthetic.tour_space import TourError, WalkableSpace
from rigor.synthetic.trajectories import Walk, poses_from_positions

WALK_SPEED_RANGE_MPS = (1.10, 1.32)  # the GT walks' median speeds
YAW_RATE_MAX_DEG_S = 90.0  # between the GT walks' 99th percentiles (82, 97 deg/s)
ACCEL_MAX_MPS2 = 0.75  # the GT walks' 95th percentiles (0.70, 0.78)
SPEED_WOBBLE = 0.09  # relative std of the slow speed changes (clipped at 2 std: <= 1.56 m/s)
SWAY_M, SWAY_PERIOD_M, BOB_M = 0.06, 9.0, 0.02  # as loop_walk's sway; GT height wobble
SMOOTH_SIGMA_M, STEP_M = 0.8, 0.05


def smooth_route(space: WalkableSpace, xy: np.ndarray, clearance_m: float, rng
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Place polyline (K, 2) -> smoothed samples every STEP_M (S, 2), their sway offsets (S, 2) and the sample
    of each place (K,); unsmoothed where smoothing or sway would come closer than ``clearance_m`` to a wall."""
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))]
    grid = np.arange(0.0, s[-1], STEP_M)
    raw = np.stack([np.interp(grid, s, xy[:, 0]), np.interp(grid, s, xy[:, 1])], axis=1)
    sigma = SMOOTH_SIGMA_M / STEP_M
    smooth = gaussian_filter1d(raw, sigma, axis=0, mode="nearest")
    tan = np.gradient(smooth, axis=0)
    tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-12)
    side = np.c_[-tan[:, 1], tan[:, 0]]
    sway = SWAY_M * np.sin(2 * np.pi * (grid / SWAY_PERIOD_M + rng.uniform()))[:, None] * side
    alpha = np.ones(len(raw))
    for _ in range(12):
        bad = space.clearance_at(raw + alpha[:, None] * (smooth + sway - raw)) < clearance_m
        if not bad.any():
            break
        hold = np.where(binary_dilation(bad, iterations=int(2 * sigma)), 0.0, alpha)
        alpha = np.minimum(alpha, gaussian_filter1d(hold, sigma / 2, mode="nearest"))
        alpha[bad] = 0.0
    pos = raw + alpha[:, None] * (smooth + sway - raw)
    if (space.clearance_at(pos) < clearance_m).any():  # the raw polyline keeps the clearance by construction
        raise TourError("internal: the tour's route comes closer to a wall than its clearance; please report")
    return raw + alpha[:, None] * (smooth - raw), alpha[:, None] * sway, np.minimum(
        np.searchsorted(grid, s), len(grid) - 1)


def time_along(base: np.ndarray, v0: float, rng) -> tuple[np.ndarray, np.ndarray]:
    """Times (S,) s and unwrapped headings (S,) rad of the samples (S, 2): speed v0 with a slow wobble, turn
    rate <= YAW_RATE_MAX_DEG_S (turning on the spot where the path reverses), |acceleration| <= ACCEL_MAX."""
    d = np.diff(base, axis=0)
    ds = np.linalg.norm(d, axis=1)
    step_h = np.arctan2(d[:, 1], d[:, 0])
    moving = ds > 1e-9
    idx = np.maximum.accumulate(np.where(moving, np.arange(len(ds)), 0))
    h = np.unwrap(step_h[idx])
    heading = np.r_[h[0], h]
    dh = np.abs(np.diff(heading))
    omega = np.radians(YAW_RATE_MAX_DEG_S)
    wobble = gaussian_filter1d(rng.normal(size=len(ds)), 3.0 / STEP_M, mode="nearest")
    wobble *= SPEED_WOBBLE / max(wobble.std(), 1e-12)
    u = v0 * (1.0 + np.clip(wobble, -2 * SPEED_WOBBLE, 2 * SPEED_WOBBLE))
    u = np.minimum(u, np.where(dh > 0, omega * ds / np.maximum(dh, 1e-12), np.inf))
    u[0] = min(u[0], np.sqrt(2 * ACCEL_MAX_MPS2 * ds[0]))  # from standing
    for i in range(1, len(u)):
        u[i] = min(u[i], np.sqrt(u[i - 1] ** 2 + 2 * ACCEL_MAX_MPS2 * ds[i]))
    for i in range(len(u) - 2, -1, -1):
        u[i] = min(u[i], np.sqrt(u[i + 1] ** 2 + 2 * ACCEL_MAX_MPS2 * ds[i + 1]))
    dt = np.maximum(np.where(u > 0, ds / np.maximum(u, 1e-12), 0.0), dh / omega)
    return np.r_[0.0, np.cumsum(np.maximum(dt, 1e-6))], heading


def sample_walk(base: np.ndarray, sway: np.ndarray, heading: np.ndarray, t: np.ndarray, length_m: float,
                rate_hz: float, camera_height_m: float, rng) -> tuple[Walk, float]:
    """Sample the timed path at ``rate_hz`` until ``length_m`` of it is walked -> (Walk, metres walked)."""
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(base, axis=0), axis=1))]
    if s[-1] < length_m:
        raise TourError(f"internal: the planned route ({s[-1]:.0f} m) is shorter than {length_m} m; please report")
    t_end = float(np.interp(length_m, s, t))
    ts = np.arange(int(np.floor(t_end * rate_hz)) + 1) / rate_hz
    xy = np.stack([np.interp(ts, t, base[:, i] + sway[:, i]) for i in range(2)], axis=1)
    bob = gaussian_filter1d(rng.normal(size=len(s)), 1.0 / STEP_M, mode="nearest")
    bob *= BOB_M / max(bob.std(), 1e-12)
    z = camera_height_m + np.interp(ts, t, np.clip(bob, -2.5 * BOB_M, 2.5 * BOB_M))
    T = poses_from_positions(np.c_[xy, z], np.interp(ts, t, heading))
    return Walk(ts, T), float(np.interp(ts[-1], t, s))
