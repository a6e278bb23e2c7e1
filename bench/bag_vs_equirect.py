"""Show number of issue 10: `rigor run` on a synthetic bag of a floor-plan walk against the same walk
synthesized as an equirect folder (same world, walk and seed), and the rotation error of
``trajectory_cam0.tum`` against the bag's GT cam0 poses.

The bag is the one ``bench/bag_quality.py`` wrote (``--bag WORK/bag``, or any ``rigor synth --format rosbag``
folder of a floor-plan walk); the equirect folder is made here with ``rigor synth`` along the same TUM walk at
3 Hz, as many panoramas as the bag gives, at the stitched size. Both are run with ``rigor run --no-flow``
and the same preset; ATE is read from each run's ``eval/metrics.json``. Rotation error of cam0: SE(3) fit of
the estimated cam0 centres to the GT ones (Umeyama, no scale), then the angle of ``R_gt^T R_fit R_est`` per
panorama.

``--folders same`` (like-for-like) renders the equirect folder instead at *the bag's own panorama poses and
times*: the levelled rig of the bag run's stitched capture (``run_bag/capture/gt/trajectory.tum``), in the
bag's world (``gt/world.json``). The simulated predictor's noise is keyed by its seed and the view indices,
so both runs then draw the same noise for the same views at the same poses; what is left between them is the
images (stitched from two JPEG fisheyes vs ray-cast), which only the descriptor (loop retrieval) and the
verification see. ``--folders tum`` is the issue's comparison (the TUM walk resampled at 3 Hz from its
start: other times along the walk, no hand); the default runs both.

Usage: ``python bench/bag_vs_equirect.py --bag DIR --plan PNG [--width 512] [--preset fast] [--folders tum same]
[--predictor-seed S] [--work DIR]``.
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
from rigor.synthetic.capture_writer import synthesize_capture  # noqa: E402
from rigor.synthetic.trajectories import Walk  # noqa: E402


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
    ap.add_argument("--folders", nargs="+", choices=("tum", "same"), default=["tum", "same"],
                    help="equirect folders to compare with: tum = the TUM walk at 3 Hz (the issue's), same = "
                    "the bag's own levelled panorama poses and times (like-for-like)")
    ap.add_argument("--predictor-seed", type=int, default=None, help="predictor.simulated.seed of every run "
                    "(default: the config's)")
    ap.add_argument("--work", type=Path, default=Path("/tmp/rigor-bench-bag-run"))
    args = ap.parse_args()
    synth = json.loads((args.bag / "gt/world.json").read_text())["synth"]
    shutil.rmtree(args.work, ignore_errors=True)
    args.work.mkdir(parents=True)
    calib = args.bag / "calib/kalibr_imucam_chain.yaml"
    common = ["--preset", args.preset, "--no-flow"]
    if args.predictor_seed is not None:
        common += ["--set", f"predictor.simulated.seed={args.predictor_seed}"]
    t_bag = rigor("run", str(args.bag / "rosbag"), "--calib", str(calib), "--set", f"stitch.width_px={args.width}",
                  *common, "--out", str(args.work / "run_bag"))
    n = len(read_tum(args.work / "run_bag/reconstruction/trajectory.tum"))
    m_bag = json.loads((args.work / "run_bag/eval/metrics.json").read_text())
    rot = cam0_rotation_errors_deg(args.work / "run_bag/reconstruction/trajectory_cam0.tum",
                                   args.bag / "gt/trajectory_cam0.tum")
    print(f"# {machine()}\n# {n} panoramas {args.width}x{args.width // 2}, preset {args.preset}, bag fisheyes "
          f"scale {synth['scale']}, {synth['cam_rate_hz']} Hz, IMU {synth['imu_rate_hz']} Hz, seed {synth['seed']}, "
          f"predictor seed {args.predictor_seed if args.predictor_seed is not None else 'default'}")
    _row("bag", m_bag, t_bag)
    for kind in args.folders:
        out = args.work / f"equirect_{kind}"
        if kind == "tum":
            rigor("synth", "--out", str(out), "--world", "floorplan", "--floorplan", args.plan, "--trajectory",
                  synth["trajectory_tum"], "--panoramas", str(n), "--size", f"{args.width}x{args.width // 2}",
                  "--seed", str(synth["seed"]))
        else:
            gt = read_tum(args.work / "run_bag/capture/gt/trajectory.tum")
            world = json.loads((args.bag / "gt/world.json").read_text())
            synthesize_capture(out, world="floorplan", size=(args.width, args.width // 2), seed=synth["seed"],
                               walk_and_world=(Walk(gt.timestamps_s, gt.poses), world))
        t_eq = rigor("run", str(out), *common, "--out", str(args.work / f"run_{kind}"))
        m_eq = json.loads((args.work / f"run_{kind}/eval/metrics.json").read_text())
        _row(f"folder ({kind})", m_eq, t_eq)
        print(f"ATE ratio bag / folder ({kind}): SE(3) {m_bag['ate_rmse_m'] / m_eq['ate_rmse_m']:.3f}, "
              f"Sim(3) {m_bag['ate_sim3_rmse_m'] / m_eq['ate_sim3_rmse_m']:.3f}")
    print(f"trajectory_cam0.tum vs GT cam0 rotation error: median {np.median(rot):.3f} deg, "
          f"p95 {np.percentile(rot, 95):.3f} deg")


def _row(name: str, m: dict, t: float) -> None:
    print(f"{name:16s} ATE SE(3) {m['ate_rmse_m']:.4f} m, Sim(3) {m['ate_sim3_rmse_m']:.4f} m, "
          f"CD {m['cd_m']:.3f} m, run {t:.0f} s")


if __name__ == "__main__":
    main()
