"""`rigor synth`: render a synthetic capture with full ground truth (docs/synthetic.md)."""
from __future__ import annotations

import time
from pathlib import Path

from rigor.errors import ConfigError


def add_parser(sub) -> None:
    p = sub.add_parser("synth", help="render a synthetic capture (panoramas + ground truth)",
                       description="Render a synthetic 360° walk-through with ground-truth poses, range, "
                                   "person masks and point cloud.")
    p.add_argument("--out", required=True, type=Path, help="new or empty output folder")
    p.add_argument("--world", choices=("loop", "floorplan"), default="loop", help="world kind (default loop)")
    p.add_argument("--walk", choices=("loop", "trajectory", "tour"), default=None,
                   help="the walk: the loop world's ring, a TUM --trajectory, or a tour through the --floorplan "
                        "(default: trajectory when --trajectory is given, else loop)")
    p.add_argument("--length-m", type=float, default=None, help="metres a tour walks (needed by --walk tour)")
    p.add_argument("--revisits", type=int, default=0,
                   help="returns of a tour to places passed >= 45 m earlier, at another heading (default 0)")
    p.add_argument("--panoramas", type=int, default=None,
                   help="number of panoramas (default 120 for loop; all of the walk for --trajectory; a tour's "
                        "follows from --length-m)")
    p.add_argument("--size", default="1024x512", help="panorama size WxH, W = 2 H (default 1024x512)")
    p.add_argument("--rate-hz", type=float, default=3.0, help="capture rate in Hz (default 3)")
    p.add_argument("--trajectory", type=Path, default=None, help="TUM walk to follow (--walk trajectory)")
    p.add_argument("--floorplan", type=Path, default=None, help="binary floor-plan PNG (0 = wall)")
    p.add_argument("--floorplan-resolution-m", type=float, default=0.01, help="metres per plan pixel")
    p.add_argument("--people", type=int, default=0, help="number of walking people (default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of textures, sway, people and tours (default 0)")
    b = p.add_argument_group("--format rosbag (a ROS 2 bag of the dual-fisheye rig, docs/bags.md)")
    b.add_argument("--format", choices=("capture", "rosbag"), default="capture",
                   help="capture: an equirect capture folder (default); rosbag: OUT/rosbag + OUT/gt + OUT/calib")
    b.add_argument("--calib", type=Path, default=None, help="Kalibr camchain of the rig (needed by rosbag); its "
                   "kalibr_imu_chain.yaml and mask_cam0/1.png beside it are used when present")
    b.add_argument("--scale", type=float, default=1.0, help="image scale of the bag (the scaled calibration is "
                   "written to OUT/calib; default 1)")
    b.add_argument("--cam-rate-hz", type=float, default=30.0, help="camera frame rate (default 30)")
    b.add_argument("--imu-rate-hz", type=float, default=1000.0, help="IMU rate (default 1000)")
    b.add_argument("--duration-s", type=float, default=None, help="seconds of images (default: the whole walk)")
    b.add_argument("--tilt-max-deg", type=float, default=15.0, help="handheld pitch/roll amplitude (default 15)")
    b.add_argument("--storage", choices=("sqlite3", "mcap"), default="sqlite3", help="bag storage (default sqlite3)")
    p.set_defaults(func=run)


def parse_size(text: str) -> tuple[int, int]:
    """'1024x512' -> (1024, 512); raises ConfigError on anything else."""
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise ConfigError(f"--size {text!r}: expected WxH, e.g. 1024x512") from None
    return w, h


def run(args) -> int:
    from rigor.cli.progress import progress
    from rigor.synthetic.capture_writer import synthesize_capture

    for flag, path in (("--trajectory", args.trajectory), ("--floorplan", args.floorplan)):
        if path is not None and not path.is_file():
            raise ConfigError(f"{flag} {path}: file not found")
    t0 = time.perf_counter()
    if args.format == "rosbag":
        return run_rosbag(args, t0)
    with progress() as show:
        cap = synthesize_capture(args.out, world=args.world, n_panoramas=args.panoramas, size=parse_size(args.size),
                                 rate_hz=args.rate_hz, trajectory_tum=args.trajectory, floorplan=args.floorplan,
                                 floorplan_resolution_m=args.floorplan_resolution_m, people=args.people,
                                 seed=args.seed, walk=args.walk, length_m=args.length_m, revisits=args.revisits,
                                 progress=show)
    w, h = cap.equirect_size
    walk = cap.ground_truth.world["synth"]["walk"]
    tour = cap.ground_truth.world.get("tour")
    what = f"a {tour['walked_m']:.0f} m tour, {tour['revisits']} revisits" if tour else f"walk {walk}"
    print(f"rigor synth: {cap.n_panoramas} panoramas {w}x{h} of the {args.world} world ({what}; "
          f"seed {args.seed}, {args.people} people) -> {args.out} in {time.perf_counter() - t0:.1f} s")
    return 0


def run_rosbag(args, t0: float) -> int:
    import cv2

    from rigor.io.calib import read_kalibr
    from rigor.synthetic.bag_writer import synthesize_bag

    if args.calib is None:
        raise ConfigError("--format rosbag needs --calib kalibr_imucam_chain.yaml (the rig to simulate)")
    if args.people:
        raise ConfigError("--format rosbag does not simulate people yet; drop --people")
    calib = read_kalibr(args.calib)
    masks = tuple(cv2.imread(str(args.calib.parent / f"mask_{c}.png"), cv2.IMREAD_GRAYSCALE)
                  if (args.calib.parent / f"mask_{c}.png").is_file() else None for c in ("cam0", "cam1"))
    synthesize_bag(args.out, calib, masks=masks, world=args.world, duration_s=args.duration_s,
                   cam_rate_hz=args.cam_rate_hz, imu_rate_hz=args.imu_rate_hz, trajectory_tum=args.trajectory,
                   floorplan=args.floorplan, floorplan_resolution_m=args.floorplan_resolution_m, seed=args.seed,
                   tilt_max_deg=args.tilt_max_deg, scale=args.scale, storage=args.storage)
    print(f"rigor synth: ROS 2 bag of the {args.world} world at {args.cam_rate_hz:g} Hz (IMU {args.imu_rate_hz:g} "
          f"Hz, scale {args.scale:g}) -> {args.out}/rosbag, calibration {args.out}/calib, ground truth "
          f"{args.out}/gt in {time.perf_counter() - t0:.1f} s")
    return 0
