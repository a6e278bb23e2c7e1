"""Issue 10: levelling error on made-up handheld motions that an IMU-only model finds hard (IMU only).

Usage::

    python bench/level_motions.py --calib CAMCHAIN [--seeds 0 1] [--imu-rate-hz 200]
        [--methods smoother velocity] [--set FIELD=VALUE] [--json OUT]

The Hilti walks (``bench/level_walks.py``) are a steady walk with a few turns; the motions here are where a
prior on the walking pace or on small accelerations is tested: a speed-up along a line, a constant-rate turn,
corners with speed dips, a U-turn with a dip, stop-and-go, and a steady walk as the control. Each is a speed
profile and a turn-rate profile (32 s), integrated into a walk, the hand of
``rigor.synthetic.handheld.HandheldMotion`` (seeded) put on it and its IMU synthesised with the calibration's
noise (``kalibr_imu_chain.yaml`` beside the camchain). Each stream is levelled as a whole by every
``level.method``; error = angle to the true up at 3 Hz frames. Printed per motion and method: median, p95 and
max over the frames of all seeds.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import machine  # noqa: E402
from bench.level_walks import level_setup, parse_level_args, window_errors  # noqa: E402
from rigor.synthetic.handheld import HandheldMotion, synthesize_imu  # noqa: E402
from rigor.synthetic.trajectories import Walk, poses_from_positions  # noqa: E402

DURATION_S = 32.0
WALK_HZ = 10.0


def _ramp(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """0 before t0, 1 after t1, a cosine step between."""
    x = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def _bumps(t: np.ndarray, centres: list[float], half_width_s: float) -> np.ndarray:
    """Sum of raised-cosine bumps (peak 1) of the given half width at ``centres``."""
    out = np.zeros_like(t)
    for c in centres:
        x = np.clip(np.abs(t - c) / half_width_s, 0.0, 1.0)
        out += 0.5 + 0.5 * np.cos(np.pi * x)
    return out


def motion_profiles(t: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per motion: walking speed (m/s) and turn rate (rad/s) at times ``t`` (s from the start)."""
    corners = [8.0, 16.0, 24.0]
    corner_rate = _bumps(t, corners, 1.0) * (np.pi / 2) / 1.0  # a raised cosine of 2 s integrates to 1 s x peak
    return {
        "steady": (np.full_like(t, 1.2), 0.05 * np.sin(2 * np.pi * t / 20.0)),
        "speed_up": (0.6 + 1.0 * _ramp(t, 8.0, 24.0), np.zeros_like(t)),
        "constant_turn": (np.full_like(t, 1.0), np.full_like(t, 0.3)),
        "corners_dips": (1.2 * (1.0 - 0.6 * _bumps(t, corners, 1.5)), corner_rate),
        "u_turn_dip": (1.2 * (1.0 - 0.75 * _bumps(t, [16.0], 2.0)), _bumps(t, [16.0], 1.5) * np.pi / 1.5),
        "stop_and_go": (1.2 * (1.0 - _bumps(t, [10.0, 22.0], 2.5)), np.zeros_like(t)),
    }


def profile_walk(speed: np.ndarray, rate: np.ndarray, t: np.ndarray) -> Walk:
    """A gravity-aligned walk (camera 1.6 m up) from speed and turn-rate profiles sampled at ``t``."""
    dt = np.diff(t, prepend=t[0])
    heading = np.cumsum(rate * dt)
    step = np.stack([np.cos(heading), np.sin(heading), np.zeros_like(t)], 1) * (speed * dt)[:, None]
    pos = np.cumsum(step, axis=0) + np.array([0.0, 0.0, 1.6])
    return Walk(t.copy(), poses_from_positions(pos, heading, sigma=0.0))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calib", required=True, help="Kalibr camchain (kalibr_imu_chain.yaml beside it)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--imu-rate-hz", type=float, default=200.0)
    ap.add_argument("--methods", nargs="+", default=["smoother", "velocity"])
    ap.add_argument("--motions", nargs="+", help="a subset of the motions (default: all)")
    args = parse_level_args(ap)
    calib, base, extra = level_setup(args)
    tw = np.arange(0.0, DURATION_S + 1e-9, 1.0 / WALK_HZ)
    rows = []
    for name, (speed, rate) in motion_profiles(tw).items():
        if args.motions and name not in args.motions:
            continue
        errs: dict[str, list[np.ndarray]] = {m: [] for m in args.methods}
        for seed in args.seeds:
            motion = HandheldMotion(profile_walk(speed, rate, tw), seed=seed)
            t0, t1 = motion.span_s
            t = np.arange(t0 + 0.05, t1 - 0.05, 1.0 / args.imu_rate_hz)
            acc, gyr = synthesize_imu(motion, calib.cam0.T_cam_imu, t, calib.imu, seed)
            up = (motion.T_world_cam0(t)[:, :3, :3] @ calib.cam0.T_cam_imu[:3, :3])[:, 2, :]
            for m in args.methods:
                cfg = base.level.model_copy(update={**extra, "method": m})
                errs[m].append(window_errors(t, acc, gyr, up, t[0], t[-1] + 1e-3, cfg, calib.imu))
        for m, es in errs.items():
            e = np.concatenate(es)
            row = {"motion": name, "method": m, "median_deg": float(np.median(e)),
                   "p95_deg": float(np.percentile(e, 95)), "max_deg": float(e.max())}
            rows.append(row)
            print(f"{name:14s} {m:9s} median {row['median_deg']:.3f} p95 {row['p95_deg']:.3f} "
                  f"max {row['max_deg']:.3f} deg", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps({"machine": machine(), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
