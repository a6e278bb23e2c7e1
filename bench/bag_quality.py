"""Show numbers of the bag front end (issue 10) on a synthetic handheld bag: levelling error against the GT
gravity direction (median, p95) and stitched-vs-direct equirect agreement (masked mean absolute intensity
difference over all covered pixels and over the two cameras' overlap, the seam).

Writes a bag with ``rigor.synthetic.bag_writer`` (floor-plan world along the Hilti floor_1 GT walk, or the
loop world), stitches it with the real stage code (``rigor.pipeline.units_stitch.stitch_bag``), then per
panorama: levelling error = angle between the estimated up (``-y`` of R_pano_body) and the true up of
cam0; the stitched panorama vs the equirect ray-cast directly at cam0's centre with the *GT* levelling
(``levelling_rotation`` of the true up), compared where the stitch covers a pixel.

Usage: ``python bench/bag_quality.py --calib CAMCHAIN [--plan PNG --walk TUM [--duration-s 20] [--scale 0.25] [--width 512]
[--cam-rate-hz 10] [--imu-rate-hz 1000] [--methods velocity smoother window complementary] [--tau-s 2]
[--remap folded two_pass] [--seed 0] [--work DIR] [--reuse-bag]]``.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import machine  # noqa: E402
from rigor.config import load_config  # noqa: E402
from rigor.io.calib import read_kalibr  # noqa: E402
from rigor.io.readers import load_capture_json  # noqa: E402
from rigor.io.store import ArtifactStore  # noqa: E402
from rigor.io.tum import read_tum  # noqa: E402
from rigor.method.level import levelling_rotation, rotate_equirect  # noqa: E402
from rigor.method.stitch import R_S_CAM0, build_maps  # noqa: E402
from rigor.pipeline.units_stitch import stitch_bag  # noqa: E402
from rigor.synthetic.bag_writer import synthesize_bag  # noqa: E402
from rigor.synthetic.raycast import Renderer  # noqa: E402
from rigor.synthetic.worlds import world_from_params  # noqa: E402


def level_errors_deg(capture, gt_cam0) -> np.ndarray:
    """Angle (deg) between estimated and true up in cam0 coordinates, per panorama."""
    idx = {round(t, 6): i for i, t in enumerate(gt_cam0.timestamps_s)}
    out = []
    for p in capture.panoramas:
        R = np.array(p.R_pano_body).reshape(3, 3)
        up_true = gt_cam0.poses[idx[round(p.timestamp_s, 6)], :3, :3].T @ np.array([0.0, 0.0, 1.0])
        out.append(np.degrees(np.arccos(np.clip(-R[1] @ up_true, -1, 1))))
    return np.array(out)


def stitch_agreement(capture, gt_cam0, renderer, maps) -> tuple[np.ndarray, np.ndarray]:
    """Per panorama: mean |stitched - direct| (0-255, over covered pixels) and the same over the seam."""
    idx = {round(t, 6): i for i, t in enumerate(gt_cam0.timestamps_s)}
    W, H = capture.equirect_size
    both = ((maps.w0 > 0) & (maps.w1 > 0)).astype(np.uint8) * 255
    cover = maps.coverage.astype(np.uint8) * 255
    full, seam = [], []
    for p in capture.panoramas:
        T = gt_cam0.poses[idx[round(p.timestamp_s, 6)]]
        R_est = np.array(p.R_pano_body).reshape(3, 3)
        R_gt = levelling_rotation(T[:3, :3].T @ np.array([0.0, 0.0, 1.0]))
        T_world_P = T.copy()
        T_world_P[:3, :3] = T[:3, :3] @ R_gt.T
        rgb, _, _ = renderer.render_equirect(T_world_P, W, H, p.timestamp_s)
        direct = rgb[..., ::-1].astype(np.float32)
        stitched = cv2.imread(str(capture.path_of(p))).astype(np.float32)
        R_S_P = R_S_CAM0 @ R_est.T
        m_cov = rotate_equirect(cover, R_S_P) > 254
        m_seam = rotate_equirect(both, R_S_P) > 254
        diff = np.abs(stitched - direct).mean(axis=2)
        full.append(float(diff[m_cov].mean()))
        seam.append(float(diff[m_seam].mean()) if m_seam.any() else float("nan"))
    return np.array(full), np.array(seam)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calib", required=True, help="Kalibr camchain (its mask_cam0/1.png beside it)")
    ap.add_argument("--plan", default=None, help="floor-plan PNG (default: the loop world)")
    ap.add_argument("--walk", default=None, help="TUM walk through the plan")
    ap.add_argument("--duration-s", type=float, default=20.0)
    ap.add_argument("--scale", type=float, default=0.25)
    ap.add_argument("--width", type=int, default=512, help="equirect width (stitch.width_px)")
    ap.add_argument("--cam-rate-hz", type=float, default=10.0)
    ap.add_argument("--imu-rate-hz", type=float, default=1000.0)
    ap.add_argument("--tau-s", type=float, nargs="+", default=[2.0], help="complementary filter time constants")
    ap.add_argument("--methods", nargs="+", default=["velocity", "smoother", "window", "complementary"],
                    help="level.method values")
    ap.add_argument("--remap", nargs="+", default=["folded", "two_pass"], help="stitch.levelling_remap values "
                    "(stitch agreement of each, with the first method's levelling)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the walk's hand, the IMU noise and the world")
    ap.add_argument("--work", default="/tmp/rigor-bench-bag")
    ap.add_argument("--reuse-bag", action="store_true", help="keep WORK/bag when it is there (the same "
                    "arguments wrote it) and only re-stitch")
    args = ap.parse_args()
    calib_path = Path(args.calib)
    calib = read_kalibr(calib_path)
    masks = tuple(cv2.imread(str(calib_path.parent / f"mask_cam{i}.png"), cv2.IMREAD_GRAYSCALE) for i in (0, 1))
    work = Path(args.work)
    t0 = time.perf_counter()
    if not (args.reuse_bag and (work / "bag/gt/world.json").is_file()):
        shutil.rmtree(work, ignore_errors=True)
        synthesize_bag(work / "bag", calib, masks=masks, world="floorplan" if args.plan else "loop",
                       duration_s=args.duration_s, cam_rate_hz=args.cam_rate_hz, imu_rate_hz=args.imu_rate_hz,
                       trajectory_tum=args.walk, floorplan=args.plan, scale=args.scale, seed=args.seed)
    for old in work.glob("capture_*"):
        shutil.rmtree(old)
    t_synth = time.perf_counter() - t0
    small = read_kalibr(work / "bag/calib/kalibr_imucam_chain.yaml")
    small_masks = tuple(cv2.imread(str(work / f"bag/calib/mask_cam{i}.png"), cv2.IMREAD_GRAYSCALE) for i in (0, 1))
    gt = read_tum(work / "bag/gt/trajectory_cam0.tum")
    renderer = Renderer(world_from_params(json.loads((work / "bag/gt/world.json").read_text())))
    print(f"# {machine()}\n# bag: {len(gt)} frames at {args.cam_rate_hz:g} Hz, IMU {args.imu_rate_hz:g} Hz, fisheye "
          f"{small.cam0.lens.size}, equirect {args.width}x{args.width // 2}, written in {t_synth:.0f} s")
    runs = [(m, None) for m in args.methods if m != "complementary"] + [
        ("complementary", t) for t in args.tau_s if "complementary" in args.methods]
    for n, (method, tau) in enumerate(runs):
        over = {"stitch.width_px": args.width, "level.method": method, "stitch.levelling_remap": args.remap[0]}
        over.update({"level.tau_s": tau} if tau else {})
        name = method + (f" tau {tau:g} s" if tau else "")
        cap = _stitched(work, small, small_masks, over, name.replace(" ", "_"))
        err = level_errors_deg(cap, gt)
        print(f"{name}: levelling error over {len(err)} panoramas: median {np.median(err):.3f} deg, "
              f"p95 {np.percentile(err, 95):.3f} deg, max {err.max():.3f} deg")
        for remap in args.remap if n == 0 else ():
            over["stitch.levelling_remap"] = remap
            cap = _stitched(work, small, small_masks, over, f"{name.replace(' ', '_')}_{remap}")
            maps = build_maps(small, load_config("paper", None, over).stitch, small_masks)
            full, seam = stitch_agreement(cap, gt, renderer, maps)
            print(f"  stitch {remap}: stitched vs direct equirect (GT levelling), mean |diff| 0-255: covered "
                  f"pixels median {np.median(full):.2f} (max {full.max():.2f}), seam median "
                  f"{np.nanmedian(seam):.2f} (max {np.nanmax(seam):.2f}); coverage {maps.coverage.mean():.4f}")


def _stitched(work: Path, small, small_masks, over: dict, name: str):
    """Stitch the bench's bag with config overrides ``over`` into ``work/capture_<name>``; its Capture."""
    cfg = load_config("paper", None, over)
    cap_dir = work / f"capture_{name}"
    stitch_bag(work / "bag/rosbag", small, work / "bag/calib/kalibr_imucam_chain.yaml", small_masks, cfg,
               ArtifactStore(str(work / "artifacts")), cap_dir)
    return load_capture_json(cap_dir)

if __name__ == "__main__":
    main()
