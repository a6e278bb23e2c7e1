"""Issue 10: levelling error against the true up on whole handheld walks and on windows of them (IMU only).

Usage::

    python bench/level_walks.py --calib CAMCHAIN [--walks floor_1.png:floor_1_run.txt ...] [--seeds 0 1 2]
        [--windows-s 30 60 0] [--methods smoother window velocity complementary] [--set FIELD=VALUE] [--json OUT]

For every walk (a floor plan and a TUM walk through it: the Hilti ground-truth walks, 134 s and 188 s) and
seed, the hand of ``rigor.synthetic.handheld.HandheldMotion`` (the synthetic bag's motion: pitch and roll up
to 15 degrees, a walking bob) is put on the walk and its IMU synthesised at 1 kHz with the calibration's
noise densities and random walks (``kalibr_imu_chain.yaml`` beside the camchain), exactly as ``rigor synth
--format rosbag`` writes it, but no image is made. The stream is cut into consecutive windows of each length
(0 = the whole walk, from its first second; a bag is levelled as one stream), and each window is levelled by
every ``level.method`` at 3 Hz frame times (the IMU's first second is its lead, as in the synthetic bag).
Error = the angle between the estimated up (``g_lp``) and the true up, both in the IMU frame. Printed per
window length and method: median and p95 over all frames of all windows and seeds, and the worst window's
median.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import machine  # noqa: E402
from rigor.config import load_config  # noqa: E402
from rigor.io.calib import read_kalibr  # noqa: E402
from rigor.method.level import gravity_at, nearest_sample  # noqa: E402
from rigor.synthetic.capture_writer import plan_capture  # noqa: E402
from rigor.synthetic.handheld import HandheldMotion, synthesize_imu  # noqa: E402

LEAD_S = 1.0  # IMU before the first frame (the synthetic bag's IMU_LEAD_S)
FRAME_HZ = 3.0
IMU_HZ = 1000.0


def walk_stream(plan: str, tum: str, seed: int, calib) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The whole walk's IMU stream ``(t, accel, gyro)`` and the true up (N, 3) in the IMU frame per sample."""
    walk, _ = plan_capture(world="floorplan", n_panoramas=None, rate_hz=FRAME_HZ, trajectory_tum=tum,
                           floorplan=plan, floorplan_resolution_m=0.01, people=0, seed=seed)
    motion = HandheldMotion(walk, seed=seed)
    t0, t1 = motion.span_s
    t = np.arange(t0 + 0.05, t1 - 0.05, 1.0 / IMU_HZ)  # inside the spline: its ends are clamped
    acc, gyr = synthesize_imu(motion, calib.cam0.T_cam_imu, t, calib.imu, seed)
    R_world_imu = motion.T_world_cam0(t)[:, :3, :3] @ calib.cam0.T_cam_imu[:3, :3]
    up = R_world_imu[:, 2, :]  # R^T e_z: the world's up in IMU coordinates
    return t, acc, gyr, up


def window_errors(t, acc, gyr, up, t0: float, t1: float, cfg, noise) -> np.ndarray:
    """Levelling errors (deg) at the 3 Hz frames of the window [t0, t1) (IMU from t0, frames from t0 + lead)."""
    sel = (t >= t0) & (t < t1)
    tw = t[sel]
    frames = nearest_sample(tw, np.arange(t0 + LEAD_S, t1 - 0.1, 1.0 / FRAME_HZ))
    g = gravity_at(tw, acc[sel], gyr[sel], frames, cfg, noise)
    g = g / np.linalg.norm(g, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.einsum("ni,ni->n", g, up[sel][frames]), -1.0, 1.0)))


def parse_level_args(ap: argparse.ArgumentParser):
    """Add ``--set FIELD=VALUE`` and ``--json`` (shared with bench/level_motions.py) and parse."""
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a level config field for every method, e.g. smoother_gyro_walk_scale=1")
    ap.add_argument("--json", help="write the numbers here")
    return ap.parse_args()


def level_setup(args):
    """Print the machine; ``(calibration, the default config, the --set overrides as a dict)``."""
    print(machine(), flush=True)
    return read_kalibr(args.calib), load_config(), {k: json.loads(v) for k, v in (kv.split("=", 1) for kv in args.set)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calib", required=True, help="Kalibr camchain (kalibr_imu_chain.yaml beside it)")
    ap.add_argument("--walks", nargs="+", default=[
        "../shared/data/hilti/floorplans/floor_1.png:../shared/data/hilti/groundtruth/floor_1_2025-05-05_run_1.txt",
        "../shared/data/hilti/floorplans/floor_2.png:../shared/data/hilti/groundtruth/floor_2_2025-05-05_run_1.txt"],
        help="PLAN.png:WALK.tum pairs")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--windows-s", type=float, nargs="+", default=[30.0, 60.0, 0.0], help="0 = the whole walk")
    ap.add_argument("--methods", nargs="+", default=["smoother", "window", "velocity", "complementary"])
    args = parse_level_args(ap)
    calib, base, extra = level_setup(args)
    errs: dict[tuple[float, str], list[np.ndarray]] = {}
    secs: dict[str, float] = {}
    for spec in args.walks:
        plan, tum = spec.split(":")
        for seed in args.seeds:
            t, acc, gyr, up = walk_stream(plan, tum, seed, calib)
            for win in args.windows_s:
                length = (t[-1] - t[0]) if win == 0 else win
                starts = np.arange(t[0], t[-1] - length + 1e-6, length) if win else [t[0]]
                for m in args.methods:
                    cfg = base.level.model_copy(update={**extra, "method": m})
                    for s in starts:
                        c0 = time.process_time()
                        e = window_errors(t, acc, gyr, up, s, s + length + (1e-3 if win == 0 else 0), cfg,
                                          calib.imu)
                        secs[m] = secs.get(m, 0.0) + time.process_time() - c0
                        errs.setdefault((win, m), []).append(e)
            print(f"{Path(tum).name} seed {seed}: {t[-1] - t[0]:.0f} s levelled", flush=True)
    rows = []
    for (win, m), es in errs.items():
        allf = np.concatenate(es)
        worst = max(float(np.median(e)) for e in es)
        rows.append({"window_s": win, "method": m, "windows": len(es), "frames": int(allf.size),
                     "median_deg": float(np.median(allf)), "p95_deg": float(np.percentile(allf, 95)),
                     "worst_window_median_deg": worst})
        print(f"window {'whole walk' if win == 0 else f'{win:.0f} s'}, {m}: {len(es)} windows, {allf.size} frames, "
              f"median {np.median(allf):.3f} deg, p95 {np.percentile(allf, 95):.3f} deg, worst window median "
              f"{worst:.3f} deg", flush=True)
    print("CPU s per method (all windows): " + ", ".join(f"{m} {s:.1f}" for m, s in secs.items()))
    if args.json:
        Path(args.json).write_text(json.dumps({"machine": machine(), "rows": rows, "cpu_s": secs}, indent=1))


if __name__ == "__main__":
    main()
