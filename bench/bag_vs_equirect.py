"""Show number of issue 10: `rigor run` on a synthetic bag of a floor-plan walk against the same walk
synthesized as an equirect folder (same world, walk and seed), and the rotation error of
``trajectory_cam0.tum`` against the bag's GT cam0 poses.

The bag is the one ``bench/bag_quality.py`` wrote (``--bag WORK/bag``, or any ``rigor synth --format rosbag``
folder of a floor-plan walk); the equirect folder is made here with ``rigor synth`` along the same TUM walk at
3 Hz, as many panoramas as the bag gives, at the stitched size. Both are run with ``rigor run --no-flow``
and the same preset; ATE is read from each run's ``eval/metrics.json``. Rotation error of cam0: SE(3) fit of
the estimated cam0 centres to the GT ones (Umeyama, no scale), then the angle of ``R_gt^T R_fit R_est`` per
panorama.

Usage: ``python bench/bag_vs_equirect.py --bag DIR --plan PNG [--width 512] [--preset fast] [--work DIR]``.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import machine  # noqa: E402
from rigor.geometry.sim3 import umeyama  # noqa: E402
from rigor.geometry.so3 import rotation_angle_deg  # noqa: E402
from rigor.io.tum import read_tum  # noqa: E402


def rigor(*args: str) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "rigor", *args], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def cam0_rotation_errors_deg(est_path: Path, gt_path: Path) -> np.ndarray:
    est, gt = read_tum(est_path), read_tum(gt_path)
    rows = {round(t, 6): i for i, t in enumerate(gt.timestamps_s)}
    k = [rows[round(t, 6)] for t in est.timestamps_s]
    fit = umeyama(est.positions, gt.positions[k], with_scale=False)
    R_est = fit.R[None] @ est.poses[:, :3, :3]
    return rotation_angle_deg(gt.poses[k, :3, :3], R_est)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bag", required=True, type=Path, help="synthetic bag folder (rosbag/, calib/, gt/)")
    ap.add_argument("--plan", required=True, help="the floor-plan PNG the bag was made from")
    ap.add_argument("--width", type=int, default=512, help="equirect width of both captures")
    ap.add_argument("--preset", default="fast")
    ap.add_argument("--work", type=Path, default=Path("/tmp/rigor-bench-bag-run"))
    args = ap.parse_args()
    synth = json.loads((args.bag / "gt/world.json").read_text())["synth"]
    shutil.rmtree(args.work, ignore_errors=True)
    args.work.mkdir(parents=True)
    calib = args.bag / "calib/kalibr_imucam_chain.yaml"
    common = ["--preset", args.preset, "--no-flow"]
    t_bag = rigor("run", str(args.bag / "rosbag"), "--calib", str(calib), "--set", f"stitch.width_px={args.width}",
                  *common, "--out", str(args.work / "run_bag"))
    n = len(read_tum(args.work / "run_bag/reconstruction/trajectory.tum"))
    rigor("synth", "--out", str(args.work / "equirect"), "--world", "floorplan", "--floorplan", args.plan,
          "--trajectory", synth["trajectory_tum"], "--panoramas", str(n), "--size", f"{args.width}x{args.width // 2}",
          "--seed", str(synth["seed"]))
    t_eq = rigor("run", str(args.work / "equirect"), *common, "--out", str(args.work / "run_equirect"))
    m_bag = json.loads((args.work / "run_bag/eval/metrics.json").read_text())
    m_eq = json.loads((args.work / "run_equirect/eval/metrics.json").read_text())
    rot = cam0_rotation_errors_deg(args.work / "run_bag/reconstruction/trajectory_cam0.tum",
                                   args.bag / "gt/trajectory_cam0.tum")
    print(f"# {machine()}\n# {n} panoramas {args.width}x{args.width // 2}, preset {args.preset}, bag fisheyes "
          f"scale {synth['scale']}, {synth['cam_rate_hz']} Hz, IMU {synth['imu_rate_hz']} Hz")
    for name, m, t in (("bag", m_bag, t_bag), ("equirect folder", m_eq, t_eq)):
        print(f"{name:16s} ATE SE(3) {m['ate_rmse_m']:.4f} m, Sim(3) {m['ate_sim3_rmse_m']:.4f} m, "
              f"CD {m['cd_m']:.3f} m, run {t:.0f} s")
    print(f"ATE ratio bag / equirect: SE(3) {m_bag['ate_rmse_m'] / m_eq['ate_rmse_m']:.3f}, "
          f"Sim(3) {m_bag['ate_sim3_rmse_m'] / m_eq['ate_sim3_rmse_m']:.3f}")
    print(f"trajectory_cam0.tum vs GT cam0 rotation error: median {np.median(rot):.3f} deg, "
          f"p95 {np.percentile(rot, 95):.3f} deg")


if __name__ == "__main__":
    main()
